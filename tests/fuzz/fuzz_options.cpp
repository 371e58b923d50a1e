// Fuzz target: the command line. The input is the arguments, one per line,
// run in-process in the fuzz folder beside a small lit scene "s.obj" (and
// its "s.mtl"); "cornell" is replaced by it, and `bench` is left out (its
// sweeps take minutes by design); an absolute path or one with ".." is
// skipped, so that nothing is read or written outside the folder. Exit code 3 (an internal error)
// is a finding, as is anything the sanitizers see.
#include <cstdlib>
#include <string>
#include <vector>

#include "apps/command_line.h"
#include "fuzz_input.h"

namespace {

constexpr const char* kScene =
    "mtllib s.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 0 1 1\nv 1 0 1\n"
    "usemtl lamp\nf 1 2 3\nusemtl wall\nf 4 5 6\n";
constexpr const char* kMaterials = "newmtl lamp\nKd 0 0 0\nKe 1 1 1\nnewmtl wall\nKd 0.5 0.5 0.5\n";

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  std::vector<std::string> args = {"radiosity"};
  // Lines; a final newline ends the last argument rather than adding "".
  for (std::size_t from = 0; from < text.size() && args.size() < 64;) {
    const std::size_t end = std::min(text.find('\n', from), text.size());
    args.push_back(text.substr(from, end - from));
    if (args.back() == "cornell") args.back() = "s.obj";
    from = end + 1;
  }
  if (args.size() > 1 && args[1] == "bench") return 0;
  // Files stay in the fuzz folder: no path may lead out of it.
  for (const std::string& a : args)
    if (a.starts_with('/') || a.find("..") != std::string::npos) return 0;
  const std::string input = std::string(kScene) + "\n---\n" + kMaterials;
  rad::fuzz::write_parts(reinterpret_cast<const std::uint8_t*>(input.data()), input.size(),
                         {"s.obj", "s.mtl"});
  // Relative names resolve in the fuzz folder; libFuzzer's own (the corpus
  // it reads next) in the folder it was started from.
  const std::filesystem::path start = std::filesystem::current_path();
  std::filesystem::current_path(rad::fuzz::folder());
  std::vector<const char*> argv;
  for (const std::string& a : args) argv.push_back(a.c_str());
  const int code = rad::app::run_command_line(static_cast<int>(argv.size()), argv.data());
  std::filesystem::current_path(start);
  if (code == 3) std::abort();
  return 0;
}
