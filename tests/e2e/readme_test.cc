// The README's usage commands, verbatim, as a new user runs them (issue 13, item 4): every ```sh
// block of "## Using it" (but `dolsim reproduce`'s, run by ReproduceValidation, and the Python
// report's, run by the python tests) runs in order in
// one bash, `set -e`, against a private dolsimd on loopback ports. At a small scale: the specs
// of examples/ are copied with "instances": 2. The only rewrites are the CLI's path, the
// examples' directory, the ports, and `curl` failing on HTTP errors (-f). Any command with a
// non-zero exit code fails the test and is named, so the README cannot drift from the CLI.
#include <fstream>
#include <regex>

#include "tests/e2e/e2e_util.h"

namespace dolsim::e2e {
namespace {

#ifndef DOLSIM_SOURCE_DIR_PATH
#error "DOLSIM_SOURCE_DIR_PATH must name the source tree"
#endif

// The ```sh blocks of the README's "## Using it" section, in order.
std::vector<std::string> UsageBlocks(const std::string& readme) {
  const size_t begin = readme.find("\n## Using it");
  if (begin == std::string::npos) return {};
  size_t end = readme.find("\n## ", begin + 1);
  if (end == std::string::npos) end = readme.size();
  const std::string section = readme.substr(begin, end - begin);
  std::vector<std::string> blocks;
  size_t at = 0;
  while ((at = section.find("```sh\n", at)) != std::string::npos) {
    at += 6;
    const size_t close = section.find("```", at);
    if (close == std::string::npos) break;
    blocks.push_back(section.substr(at, close - at));
    at = close + 3;
  }
  return blocks;
}

std::string ReplaceAll(std::string s, const std::string& from, const std::string& to) {
  for (size_t at = 0; (at = s.find(from, at)) != std::string::npos; at += to.size()) {
    s.replace(at, from.size(), to);
  }
  return s;
}

using ReadmeTest = DolsimdTest;

TEST_F(ReadmeTest, UsageCommandsRunVerbatim) {
  const fs::path source = DOLSIM_SOURCE_DIR_PATH;
  const std::vector<std::string> blocks = UsageBlocks(ReadFileOrEmpty(source / "README.md"));
  ASSERT_GE(blocks.size(), 3u) << "README.md: no ```sh blocks under '## Using it'";

  // Small-scale copies of the examples.
  const fs::path examples = dir_.path() / "examples";
  fs::create_directories(examples);
  static const std::regex kInstances(R"("instances":\s*[0-9]+)");
  for (const auto& entry : fs::directory_iterator(source / "examples")) {
    if (entry.path().extension() != ".json") continue;
    WriteFile((examples / entry.path().filename()).string(),
              std::regex_replace(ReadFileOrEmpty(entry.path()), kInstances, "\"instances\": 2"));
  }

  std::string script =
      "set -eE -o pipefail\n"
      "trap 'echo \"README command failed with exit code $?: $BASH_COMMAND\" >&2' ERR\n"
      "curl() { command curl -f --max-time 120 \"$@\"; }\n";
  int commands = 0;
  for (const std::string& block : blocks) {
    if (block.find(" reproduce ") != std::string::npos) continue;  // ReproduceValidation
    if (block.starts_with("PYTHONPATH=")) continue;  // the Python client's tests (label python)
    std::string b = ReplaceAll(block, "D=build/clients/cli/dolsim", "D=" + CliPath());
    b = ReplaceAll(b, " examples/", " " + examples.string() + "/");
    b = ReplaceAll(b, "$(cat examples/", "$(cat " + examples.string() + "/");
    b = ReplaceAll(b, "localhost:8080", "127.0.0.1:" + std::to_string(server_.http_port()));
    b = ReplaceAll(b, "localhost:50051", address());
    script += b;
    commands += static_cast<int>(std::count(block.begin(), block.end(), '\n'));
  }
  ASSERT_GE(commands, 20) << script;
  const std::string script_path = dir_.File("readme.sh");
  WriteFile(script_path, script);

  // cwd: the temp dir (the commands write export-$ID/ and ch6.db there).
  const std::string run = "cd '" + dir_.path().string() + "' && DOLSIM_SERVER=" + address() +
                          " exec bash '" + script_path + "'";
  const ProcessResult r = RunProcess("/bin/bash", {"-c", run}, 900);
  EXPECT_EQ(r.exit_code, 0) << r.Describe() << "\n--- script ---\n" << script;

  // Run 1 is a foraging run: --kind entropy is bad input naming the flag, not the RPCs.
  const ProcessResult wrong = RunCli({"trace", "1", "--kind", "entropy", "--server", address()});
  EXPECT_EQ(wrong.exit_code, kExitBadInput) << wrong.Describe();
  EXPECT_NE(wrong.err.find("--kind entropy is for SANET runs"), std::string::npos) << wrong.err;
  EXPECT_EQ(wrong.err.find("GetEntropyTrace"), std::string::npos) << wrong.err;
}

}  // namespace
}  // namespace dolsim::e2e
