#!/usr/bin/env bash
# fgs_calibrate under mpirun (docs/fleet.md), run by ctest in an MPI build:
#   fleet_mpi_test.sh BUILD_DIR SOURCE_DIR MPIRUN CASE
# CASE:
#   same_answer  a simulated fleet of 5 logs of unequal length, with and
#                without truths and --estimate_noise: mpirun -np 1, 2 and 3,
#                at --threads 1 and 2, write the same calibrated setup, byte
#                for byte (every value and covariance entry), and print the
#                same report (iterations, cost, fit) as one process; and so
#                with a range scale under --marginal_scales.
#   presence     a sensor that only the last log has rows of (another rank's
#                than rank 0's): the same answer on 1, 2 and 3 ranks; a
#                sensor no log has rows of is named as not observable, as in
#                one process.
#   bad_row      a bad row in the last log (the last rank's): every rank
#                count fails with the one-process message (file and line),
#                exits non-zero, writes nothing and does not hang; the same
#                for a row only the log's graph rejects (found by the last
#                rank alone, while building); and more ranks than logs is
#                an error.
#   dead_rank    rank 1 killed while rank 0 waits on it: mpirun fails, and
#                nothing is written.
#   smooth_many  fgs_smooth --logs on 1, 2 and 3 ranks (one log with a bad
#                row): the same files, byte for byte, the same table (but
#                for the seconds) and the same exit status as one process.
set -euo pipefail
build="$1"
source_dir="$2"
mpirun="$3"
case_name="$4"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
# No MPI warnings about the network of a container.
export OMPI_MCA_btl=self,vader OMPI_MCA_btl_vader_single_copy_mechanism=none
export OMPI_MCA_rmaps_base_oversubscribe=1
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cd "$work"
calibrate="$build/fgs_calibrate"
fail() {
  echo "FAILED: $*" >&2
  exit 1
}
run_mpi() {  # NP, then fgs_calibrate's arguments
  local np="$1"
  shift
  timeout 120 "$mpirun" --oversubscribe -np "$np" "$calibrate" "$@"
}

# A fleet of logs of the radar setup (data/radar) with a true gnss offset.
make_fleet() {  # SETUP N
  local setup="$1" n="$2"
  sed 's/prior_std: \[5, 5\]}/prior_std: [5, 5], true_value: [1.2, -0.8]}/' \
    "$setup" > sim.yaml
  grep -q true_value sim.yaml || fail "no true_value in the simulation setup"
  : > logs.txt
  : > truths.txt
  for i in $(seq 1 "$n"); do
    "$build/fgs_simulate" --setup=sim.yaml --duration=$((100 + 60 * i)) \
      --seed="$i" --log="log$i.csv" --truth="truth$i.csv" > /dev/null
    echo "log$i.csv" >> logs.txt
    echo "truth$i.csv" >> truths.txt
  done
}

# One process's answer against every rank and thread count's.
same_answer() {  # fgs_calibrate's arguments (without --out)
  "$calibrate" "$@" --out=one.yaml --quiet > one.txt 2>&1 ||
    fail "one process: $(cat one.txt)"
  grep -v '^wrote' one.txt > one.report
  for np in 1 2 3; do
    for threads in 1 2; do
      rm -f many.yaml
      run_mpi "$np" "$@" --out=many.yaml --quiet --threads="$threads" \
        > many.txt 2>&1 || fail "-np $np --threads $threads: $(cat many.txt)"
      cmp -s one.yaml many.yaml ||
        fail "-np $np --threads $threads ($*): another calibrated setup:
$(diff one.yaml many.yaml)"
      grep -v '^wrote' many.txt > many.report
      diff -u one.report many.report ||
        fail "-np $np --threads $threads ($*): another report"
    done
  done
  echo "same answer on 1, 2 and 3 ranks ($*): $(head -1 one.txt)"
}

# One process fails with a message matching PATTERN; so does mpirun at each
# rank count, with the same one-line message, without hanging or writing.
same_failure() {  # PATTERN "NP ..." fgs_calibrate's arguments (without --out)
  local pattern="$1" counts="$2"
  shift 2
  rm -f one.yaml many.yaml
  set +e
  "$calibrate" "$@" --out=one.yaml > /dev/null 2> one.err
  local one=$?
  set -e
  [ "$one" -ne 0 ] || fail "one process accepted it ($*)"
  grep -q "$pattern" one.err || fail "one process: $(cat one.err)"
  for np in $counts; do
    set +e
    run_mpi "$np" "$@" --out=many.yaml > /dev/null 2> many.err
    local many=$?
    set -e
    [ "$many" -ne 124 ] || fail "-np $np hung ($*)"
    [ "$many" -ne 0 ] || fail "-np $np accepted it ($*)"
    diff -u <(grep 'error' one.err) <(grep 'error' many.err) ||
      fail "-np $np: another message ($*)"
    [ "$(grep -c error many.err)" -eq 1 ] ||
      fail "-np $np: not one line: $(cat many.err)"
    [ ! -e many.yaml ] && [ ! -e one.yaml ] || fail "-np $np wrote an output"
  done
}

case "$case_name" in
  same_answer)
    make_fleet "$source_dir/data/radar/setup.yaml" 5
    cp "$source_dir/data/radar/setup.yaml" setup.yaml
    same_answer --setup=setup.yaml --logs=@logs.txt
    same_answer --setup=setup.yaml --logs=@logs.txt --truths=@truths.txt \
      --estimate_noise
    # The scales' marginal likelihood: its leverage summed log by log. A
    # range beacon with a scale (one true value for every log).
    cp "$source_dir/data/radar/setup.yaml" scaled.yaml
    printf '%s\n' '  beacon:' '    type: range' '    position: [0, 50]' \
      '    std: [0.3]' '    scale: {model: constant, prior_std: [0.1]}' \
      '    rate: 1.0' >> scaled.yaml
    make_fleet scaled.yaml 5
    sed -i 's/prior_std: \[0.1\]}/prior_std: [0.1], true_value: [0.03]}/' \
      sim.yaml
    for i in $(seq 1 5); do
      "$build/fgs_simulate" --setup=sim.yaml --duration=$((100 + 60 * i)) \
        --seed="$i" --log="log$i.csv" --truth="truth$i.csv" > /dev/null
    done
    same_answer --setup=scaled.yaml --logs=@logs.txt --marginal_scales
    ;;
  presence)
    make_fleet "$source_dir/data/radar/setup.yaml" 4
    # The last log also has a range to a beacon, with an offset to learn.
    cat "$source_dir/data/radar/setup.yaml" > beacon.yaml
    cat >> beacon.yaml << 'EOF'
  beacon:
    type: range
    position: [0, 50]
    std: [0.3]
    bias: {model: constant, prior_std: [2], true_value: [0.4]}
    rate: 1.0
EOF
    sed 's/prior_std: \[5, 5\]}/prior_std: [5, 5], true_value: [1.2, -0.8]}/' \
      beacon.yaml > sim_beacon.yaml
    "$build/fgs_simulate" --setup=sim_beacon.yaml --duration=300 --seed=9 \
      --log=log5.csv --truth=truth5.csv > /dev/null
    echo log5.csv >> logs.txt
    grep -q ',beacon,' log5.csv || fail "no beacon rows in log5.csv"
    same_answer --setup=beacon.yaml --logs=@logs.txt
    # A sensor no log has rows of: named, as in one process.
    cat beacon.yaml > unseen.yaml
    cat >> unseen.yaml << 'EOF'
  unseen:
    type: range
    position: [10, 10]
    std: [0.3]
    bias: {model: constant}
EOF
    rm -f one.yaml many.yaml
    set +e
    "$calibrate" --setup=unseen.yaml --logs=@logs.txt --out=one.yaml \
      > /dev/null 2> one.err
    one=$?
    run_mpi 2 --setup=unseen.yaml --logs=@logs.txt --out=many.yaml \
      > /dev/null 2> many.err
    many=$?
    set -e
    [ "$one" -ne 0 ] && [ "$many" -ne 0 ] || fail "exit codes $one and $many"
    grep -q "sensor 'unseen' bias is not observable" one.err ||
      fail "one process: $(cat one.err)"
    diff -u <(grep 'error' one.err) <(grep 'error' many.err) ||
      fail "another message on 2 ranks"
    [ ! -e one.yaml ] && [ ! -e many.yaml ] || fail "an output was written"
    echo "unobservable: $(grep error many.err)"
    ;;
  bad_row)
    make_fleet "$source_dir/data/radar/setup.yaml" 4
    cp "$source_dir/data/radar/setup.yaml" setup.yaml
    # Line 40 of the last log: a value that is not a number.
    sed -i '40s/,[^,]*$/,not_a_number/' log4.csv
    same_failure 'log4.csv:40:' "1 2 3 4" --setup=setup.yaml --logs=@logs.txt
    echo "bad row: $(grep error many.err)"
    # A row that reading accepts but the graph of its log does not (an
    # integrated sensor's row 1e-7 s after its previous one, within the
    # time resolution): found by the last rank alone while building.
    cp "$source_dir/data/radar/setup.yaml" wheel.yaml
    printf '%s\n' '  wheel:' '    type: distance' '    std: [0.05]' \
      '    scale: {model: constant, prior_std: [0.1]}' '    rate: 1.0' \
      >> wheel.yaml
    make_fleet wheel.yaml 3
    line="$(grep -n ',wheel,' log3.csv | sed -n 2p | cut -d: -f1)"
    t="$(sed -n "${line}p" log3.csv | cut -d, -f1)"
    sed -i "${line}a ${t}.0000001,wheel,0.1" log3.csv
    same_failure "log3.csv:$((line + 1)):.*shares the state" "2 3" \
      --setup=wheel.yaml --logs=@logs.txt
    echo "graph fault: $(grep error many.err)"
    set +e
    run_mpi 5 --setup=setup.yaml --logs=log1.csv,log2.csv --out=many.yaml \
      > /dev/null 2> many.err
    many=$?
    set -e
    [ "$many" -ne 0 ] || fail "5 ranks over 2 logs ran"
    grep -q 'give at most one rank per log' many.err ||
      fail "5 ranks over 2 logs: $(cat many.err)"
    [ "$(grep -c error many.err)" -eq 1 ] || fail "not one line: $(cat many.err)"
    ;;
  dead_rank)
    make_fleet "$source_dir/data/radar/setup.yaml" 3
    cp "$source_dir/data/radar/setup.yaml" setup.yaml
    # Rank 1 counts the rows of log 2, a pipe nobody writes: it waits
    # there, and rank 0 waits on it, until rank 1 is killed.
    rm log2.csv
    mkfifo log2.csv
    set +e
    timeout 120 "$mpirun" --oversubscribe -np 2 sh -c \
      'echo $$ > "pid.$OMPI_COMM_WORLD_RANK"; exec "$0" "$@"' "$calibrate" \
      --setup=setup.yaml --logs=@logs.txt --out=many.yaml \
      > /dev/null 2> many.err &
    job=$!
    for _ in $(seq 1 200); do
      [ -s pid.1 ] && break
      sleep 0.05
    done
    [ -s pid.1 ] || fail "rank 1 did not start"
    sleep 1
    kill -9 "$(cat pid.1)"
    wait "$job"
    status=$?
    set -e
    [ "$status" -ne 0 ] || fail "mpirun succeeded with a dead rank"
    [ "$status" -ne 124 ] || fail "mpirun hung with a dead rank"
    [ ! -e many.yaml ] || fail "an output was written"
    echo "dead rank: mpirun exited with $status and wrote nothing"
    ;;
  smooth_many)
    make_fleet "$source_dir/data/radar/setup.yaml" 5
    cp "$source_dir/data/radar/setup.yaml" setup.yaml
    sed -i '30s/,[^,]*$/,not_a_number/' log3.csv
    table() { sed -e 's/ *[0-9.]* *\(FAILED.*\)\?$//' -e 's/ in [0-9.]* s / /' \
      -e 's/on .* thread(s).*/on N/' "$1"; }
    set +e
    "$build/fgs_smooth" --setup=setup.yaml --logs=@logs.txt --out_dir=one \
      --quiet > one.txt 2> one.err
    one=$?
    set -e
    [ "$one" -eq 1 ] || fail "one process: exit $one"
    grep -q 'log3.csv:30:' one.txt || fail "one process: $(cat one.txt)"
    for np in 1 2 3; do
      rm -rf many
      set +e
      timeout 120 "$mpirun" --oversubscribe -np "$np" "$build/fgs_smooth" \
        --setup=setup.yaml --logs=@logs.txt --out_dir=many --threads=2 \
        --quiet > many.txt 2> many.err
      many=$?
      set -e
      [ "$many" -ne 0 ] || fail "-np $np: a failed log, but exit 0"
      diff -r one many || fail "-np $np wrote other files"
      diff -u <(table one.txt) <(table many.txt) || fail "-np $np: another table"
      diff -u <(grep error one.err) <(grep error many.err) ||
        fail "-np $np: another error"
    done
    echo "smooth many: $(tail -1 many.txt)"
    ;;
  *)
    fail "unknown case $case_name"
    ;;
esac
