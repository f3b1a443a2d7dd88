// fgs as a library: the consumer in examples/consumer (a CMake project that
// calls find_package(fgs) and links fgs::fgs_solver) configures, builds and
// smooths data/radar, against the build tree (-Dfgs_DIR) and against an
// installed fgs (cmake --install, -DCMAKE_PREFIX_PATH). A broken export, a
// header left out of the install or a missing dependency fails here.

#include <string>

#include "gtest/gtest.h"
#include "tests/test_util.h"

namespace fgs::testing {
namespace {

// Configures and builds the consumer in DIR/build with CMAKE_ARGS, runs it
// on data/radar and checks what it prints.
void BuildAndRunConsumer(const std::string& dir,
                         const std::string& cmake_args) {
  const std::string src = SourceDir() + "/examples/consumer";
  const RunResult configure =
      RunShell("cmake -S " + src + " -B " + dir + "/build " + cmake_args +
               " -DCMAKE_BUILD_TYPE=Release");
  ASSERT_EQ(configure.exit_code, 0) << configure.out << configure.err;
  const RunResult build = RunShell("cmake --build " + dir + "/build -j 2");
  ASSERT_EQ(build.exit_code, 0) << build.out << build.err;
  const std::string data = SourceDir() + "/data/radar";
  const RunResult run = RunShell(dir + "/build/smooth_one " + data +
                                 "/setup.yaml " + data + "/log.csv");
  ASSERT_EQ(run.exit_code, 0) << run.out << run.err;
  EXPECT_NE(run.out.find("601 states, last at t=300"), std::string::npos)
      << run.out;
}

TEST(ConsumerBuild, AgainstTheBuildTree) {
#ifdef FGS_SANITIZED
  GTEST_SKIP() << "a packaging check: run in the plain build";
#endif
  BuildAndRunConsumer(MakeTempDir(), "-Dfgs_DIR=" + BinaryDir());
}

TEST(ConsumerBuild, AgainstAnInstalledFgs) {
#ifdef FGS_SANITIZED
  GTEST_SKIP() << "a packaging check: run in the plain build";
#endif
  const std::string dir = MakeTempDir();
  const RunResult install = RunShell("cmake --install " + BinaryDir() +
                                     " --prefix " + dir + "/prefix");
  ASSERT_EQ(install.exit_code, 0) << install.out << install.err;
  ASSERT_TRUE(FileExists(dir + "/prefix/include/fgs/solver/batch_smoother.h"));
  BuildAndRunConsumer(dir, "-DCMAKE_PREFIX_PATH=" + dir + "/prefix");
}

}  // namespace
}  // namespace fgs::testing
