#!/usr/bin/python3
"""Reruns every example in README.md and writes its real output back.

  tools/update_readme_examples.py [--build build] [--check]

A fenced block whose lines start with "$ " is a shell session, read as
tests/readme_examples_test.cc reads it: each "$ " line (with its "    "
continuation lines after a trailing "\\") is a command, the lines up to the
next command its output. The block runs as one bash script in a fresh
folder with links to the clone's data/ and tools/ and to the build tree as
build/. Each command's output in README.md is replaced by what it prints; a
"..." line stays, and cuts the output there. A command that fails stops the
update, and README.md is left as it was. --check only reports the blocks
that would change.
"""
import argparse
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def sessions(lines):
    """[(block of commands)], each command [first_line, last_line, out_begin,
    out_end, text, expected]; line indices into lines."""
    found, block, in_fence, continued = [], [], False, False
    for i, line in enumerate(lines):
        if line.startswith("```"):
            if in_fence and block:
                for c in block:
                    if c["out_end"] is None:
                        c["out_end"] = i
                found.append(block)
            block, in_fence, continued = [], not in_fence, False
            continue
        if not in_fence:
            continue
        if continued:
            block[-1]["text"] += "\n" + line
            block[-1]["out_begin"] = i + 1
        elif line.startswith("$ "):
            if block and block[-1]["out_end"] is None:
                block[-1]["out_end"] = i
            block.append({"text": line[2:], "out_begin": i + 1,
                          "out_end": None, "line": i + 1})
        continued = bool(line) and line.endswith("\\") and (
            continued or line.startswith("$ "))
    return found


def run(block, build):
    work = tempfile.mkdtemp()
    script = ["set -u", "cd " + work,
              "ln -s %s/data data" % ROOT, "ln -s %s/tools tools" % ROOT,
              "ln -s %s build" % os.path.abspath(build),
              "export PATH=/usr/bin:$PATH"]
    for i, c in enumerate(block):
        script += ["echo '@@command %d'" % i, c["text"], 'echo "@@status $?"']
    out = subprocess.run(["bash", "-c", "\n".join(script)],
                         capture_output=True, text=True).stdout
    outputs, status, current = [[] for _ in block], [None] * len(block), -1
    for line in out.split("\n"):
        if line.startswith("@@command "):
            current = int(line[10:])
        elif line.startswith("@@status ") and current >= 0:
            status[current] = int(line[9:])
        elif current >= 0:
            outputs[current].append(line)
    for o in outputs:
        while o and o[-1] == "":
            o.pop()
    return outputs, status


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--build", default=os.path.join(ROOT, "build"))
    parser.add_argument("--check", action="store_true")
    args = parser.parse_args()
    path = os.path.join(ROOT, "README.md")
    lines = open(path).read().split("\n")
    replacements = []  # (begin, end, new lines)
    for block in sessions(lines):
        outputs, status = run(block, args.build)
        for c, out, st in zip(block, outputs, status):
            if st != 0:
                sys.exit("README.md:%d: the command failed (status %s): %s"
                         % (c["line"], st, c["text"]))
            old = lines[c["out_begin"]:c["out_end"]]
            if "..." in old:
                new = out[:old.index("...")] + ["..."]
            else:
                new = out
            if new != old:
                replacements.append((c["out_begin"], c["out_end"], new))
                print("README.md:%d: output changed" % c["line"])
    if args.check or not replacements:
        return 1 if (args.check and replacements) else 0
    for begin, end, new in sorted(replacements, reverse=True):
        lines[begin:end] = new
    with open(path + ".tmp", "w") as f:
        f.write("\n".join(lines))
    os.replace(path + ".tmp", path)
    print("updated %d outputs in README.md" % len(replacements))
    return 0


if __name__ == "__main__":
    sys.exit(main())
