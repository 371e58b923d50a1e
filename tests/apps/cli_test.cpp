// The command line as a user meets it: help, errors, outputs, report.
#include <gtest/gtest.h>

#include <tiny_gltf.h>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "support/test_scenes.h"

namespace rad {
namespace {

using test::run_cli;

nlohmann::json read_report(const std::string& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

TEST(Cli, HelpDescribesEveryOption) {
  const auto r = run_cli("solve --help");
  EXPECT_EQ(r.exit_code, 0);
  for (const char* option :
       {"--max-edge", "--solver", "--tolerance", "--threads", "--seed", "--report", "--image",
        "--off", "--ascii", "--camera", "--shading", "--quiet", "--no-contact-edges",
        "--no-final-gather", "--no-smooth-links", "--adaptive", "--leaf-growth", "--remesh"})
    EXPECT_NE(r.output.find(option), std::string::npos) << option;
  EXPECT_EQ(run_cli("--help").exit_code, 0);
  EXPECT_EQ(run_cli("render --help").exit_code, 0);
  const auto mesh_help = run_cli("mesh --help");
  EXPECT_EQ(mesh_help.exit_code, 0);
  for (const char* option : {"--max-edge", "--variation", "--max-patches", "--max-passes"})
    EXPECT_NE(mesh_help.output.find(option), std::string::npos) << option;
}

TEST(Cli, SolveWritesEveryOutputAndAReport) {
  test::TempDir dir;
  const auto r = run_cli("solve cornell --max-edge 120 -o " + dir.file("c.ply") + " --off " +
                         dir.file("c.off") + " --image " + dir.file("c.png") +
                         " --width 32 --height 32 --report " + dir.file("r.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("patches"), std::string::npos);
  EXPECT_NE(r.output.find("iterations"), std::string::npos);
  // The default solver is hierarchical (its summary counts the hierarchy).
  EXPECT_NE(r.output.find("hierarchy: "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find(", links "), std::string::npos) << r.output;
  EXPECT_EQ(dir.entries(), 4u);
  const nlohmann::json report = read_report(dir.file("r.json"));
  for (const char* key : {"patches", "links", "rays", "iterations", "residual", "threads",
                          "peak_memory_bytes", "stages"})
    EXPECT_TRUE(report.contains(key)) << key;
  for (const char* stage : {"load", "mesh", "form_factors", "solve", "render", "write"})
    EXPECT_TRUE(report["stages"].contains(stage)) << stage;
  EXPECT_GT(report["patches"].get<int>(), 50);
  EXPECT_LT(report["residual"].get<double>(), 1e-4);
  // Memory: each stage's peak (the high-water mark reset at each stage),
  // and what the large structures hold. The links and elements live
  // through the link stage, so its peak holds them; the run's peak is the
  // largest stage's.
  const nlohmann::json& memory = report["memory"];
  long long largest = 0;
  for (const char* stage : {"load", "mesh", "form_factors", "solve", "render", "write"}) {
    ASSERT_TRUE(memory["stage_peak_bytes"].contains(stage)) << stage;
    largest = std::max(largest, memory["stage_peak_bytes"][stage].get<long long>());
  }
  EXPECT_GE(report["peak_memory_bytes"].get<long long>(), largest);
  for (const char* part : {"mesh_bytes", "links_bytes", "elements_bytes", "bvh_bytes"})
    EXPECT_GT(memory[part].get<long long>(), 0) << part;
  EXPECT_GE(memory["stage_peak_bytes"]["form_factors"].get<long long>(),
            memory["links_bytes"].get<long long>() + memory["elements_bytes"].get<long long>());
  EXPECT_EQ(memory["accounted_bytes"].get<long long>(),
            memory["mesh_bytes"].get<long long>() + memory["links_bytes"].get<long long>() +
                memory["link_samples_bytes"].get<long long>() +
                memory["elements_bytes"].get<long long>() +
                memory["clusters_bytes"].get<long long>() + memory["bvh_bytes"].get<long long>());
}

// The mesher's contact edges and the hierarchical final gather can be left
// out, and the report says what the mesh got.
// `--trace`: a Chrome trace of the stages (thread 0) and of every parallel
// loop's chunks (each worker's thread), each chunk inside its stage's span,
// and no more chunk time in a stage than its threads could give it.
TEST(Cli, TraceRecordsTheStagesAndTheirChunks) {
  test::TempDir dir;
  const auto r = run_cli("solve cornell -q --threads 2 -o " + dir.file("c.ply") + " --trace " +
                         dir.file("t.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream in(dir.file("t.json"));
  const nlohmann::json trace = nlohmann::json::parse(in);
  std::map<std::string, std::vector<std::pair<double, double>>> spans;
  std::map<std::string, double> chunk_time;
  for (const nlohmann::json& e : trace["traceEvents"]) {
    EXPECT_EQ(e["ph"], "X");
    if (e["cat"] == "stage") {
      EXPECT_EQ(e["tid"], 0);
      spans[e["name"]].push_back(
          {e["ts"].get<double>(), e["ts"].get<double>() + e["dur"].get<double>()});
    }
  }
  std::size_t chunks = 0;
  for (const nlohmann::json& e : trace["traceEvents"]) {
    if (e["cat"] != "chunk") continue;
    ++chunks;
    EXPECT_GE(e["tid"].get<int>(), 1);
    EXPECT_GE(e["args"]["loop"].get<int>(), 1);  // which loop, numbered from 1
    const double begin = e["ts"], end = begin + e["dur"].get<double>();
    bool inside = false;
    for (const auto& [b, f] : spans[e["name"]])
      inside = inside || (begin >= b - 1e-3 && end <= f + 1e-3);
    EXPECT_TRUE(inside) << e["name"] << " at " << begin;
    chunk_time[e["name"]] += end - begin;
  }
  EXPECT_GT(chunks, 1000u);
  for (const char* stage : {"load", "mesh", "form_factors", "solve", "write"})
    EXPECT_TRUE(spans.contains(stage)) << stage;
  for (const auto& [stage, time] : chunk_time) {
    double wall = 0;
    for (const auto& [b, f] : spans[stage]) wall += f - b;
    EXPECT_LE(time, 2 * wall * 1.01 + 1) << stage;
  }
  EXPECT_GT(chunk_time["form_factors"], 0);
  // The profile beside the events: work >= span > 0 for the links' stage,
  // and more workers never predicted slower.
  bool found = false;
  for (const nlohmann::json& p : trace["otherData"]["profile"]) {
    if (p["stage"] != "form_factors") continue;
    found = true;
    EXPECT_GE(p["work_seconds"].get<double>(), p["span_seconds"].get<double>());
    EXPECT_GT(p["span_seconds"].get<double>(), 0);
    // Its serial part by step, all of it (the refinement's steps named).
    double by_steps = 0;
    bool refinement_named = false;
    for (const nlohmann::json& step : p["serial_steps"]) {
      by_steps += step["seconds"].get<double>();
      refinement_named = refinement_named || step["step"].get<std::string>().starts_with("refine");
    }
    EXPECT_NEAR(by_steps, p["serial_seconds"].get<double>(), 1e-6);
    EXPECT_TRUE(refinement_named);
    double previous = INFINITY;
    for (const char* w : {"1", "2", "4", "8", "16", "32", "64"}) {
      EXPECT_LE(p["predicted_seconds"][w].get<double>(), previous * (1 + 1e-12)) << w;
      previous = p["predicted_seconds"][w].get<double>();
    }
  }
  EXPECT_TRUE(found);
  // A wrong extension is refused before anything is written.
  const auto bad =
      run_cli("solve cornell -q -o " + dir.file("d.ply") + " --trace " + dir.file("t.txt"));
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.output.find("--trace"), std::string::npos) << bad.output;
  EXPECT_FALSE(std::filesystem::exists(dir.file("d.ply")));
}

// Where no loop's chunk runs, a named step (parallel::TraceSpan) says
// what the thread that runs the stages is doing: on the Cornell box's
// default solve no stretch of a stage over 1 ms is accounted for by
// neither (issue 17). A step left out makes every run fail; a run that a
// loaded machine preempted between two steps is tried again (3 runs).
// Returns the largest unaccounted stretch of a traced run, and where.
std::pair<double, std::string> largest_unaccounted(const nlohmann::json& trace) {
  using Span = std::pair<double, double>;
  std::vector<std::pair<Span, std::string>> stages;
  std::vector<Span> covered;  // chunks and steps
  std::vector<std::pair<Span, std::string>> steps;
  for (const nlohmann::json& e : trace["traceEvents"]) {
    const double begin = e["ts"], end = begin + e["dur"].get<double>();
    if (e["cat"] == "stage") stages.push_back({{begin, end}, e["name"]});
    if (e["cat"] == "chunk" || e["cat"] == "step") covered.push_back({begin, end});
    if (e["cat"] == "step") steps.push_back({{begin, end}, e["name"]});
  }
  std::ranges::sort(covered);
  std::pair<double, std::string> worst{0.0, ""};
  for (const auto& [stage, name] : stages) {
    double at = stage.first;
    auto gap_to = [&](double until) {
      if (until - at > worst.first) {
        std::string before;  // the last step that ended before the gap
        for (const auto& [span, step] : steps)
          if (span.second <= at + 1e-3) before = step;
        worst = {until - at, name + " at " + std::to_string(at) + " us, after '" + before + "'"};
      }
    };
    for (const auto& [begin, end] : covered) {
      if (end <= stage.first || begin >= stage.second) continue;
      if (begin > at) gap_to(begin);
      at = std::max(at, end);
    }
    if (stage.second > at) gap_to(stage.second);
  }
  return worst;
}

TEST(Cli, TraceStepsAccountForEveryGapBetweenLoops) {
  test::TempDir dir;
  std::pair<double, std::string> worst;
  for (int run = 0; run < 3; ++run) {
    const auto r =
        run_cli("solve cornell -q -o " + dir.file("c.ply") + " --trace " + dir.file("t.json"));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    std::ifstream in(dir.file("t.json"));
    const nlohmann::json trace = nlohmann::json::parse(in);
    bool named = false;
    for (const nlohmann::json& e : trace["traceEvents"])
      named = named || (e["cat"] == "step" && e["name"] == "refine: new links" &&
                        e["args"]["stage"] == "form_factors" && e["tid"] == 0);
    EXPECT_TRUE(named);
    worst = largest_unaccounted(trace);
    if (worst.first <= 1000) break;  // microseconds
  }
  EXPECT_LE(worst.first, 1000) << worst.second;
}

TEST(Cli, ContactEdgesTheFinalGatherAndTheSmoothLinksCanBeLeftOut) {
  test::TempDir dir;
  auto report_of = [&](const std::string& args) {
    const auto r = run_cli("solve cornell -q --report " + dir.file("r.json") + " " + args);
    EXPECT_EQ(r.exit_code, 0) << r.output;
    return read_report(dir.file("r.json"));
  };
  EXPECT_GE(report_of("--max-edge 120")["contact_edges"].get<int>(), 8);
  EXPECT_EQ(report_of("--max-edge 120 --no-contact-edges")["contact_edges"].get<int>(), 0);
  const auto gathered = report_of("--solver hierarchical --epsilon 1e-4 --min-area 1e-4");
  const auto plain =
      report_of("--solver hierarchical --epsilon 1e-4 --min-area 1e-4 --no-final-gather");
  EXPECT_GT(gathered["hierarchical"]["final_gather_links"].get<long long>(), 0);
  EXPECT_EQ(plain["hierarchical"]["final_gather_links"].get<long long>(), 0);
  // The same refinement; the final gather then drops the links that carry nothing.
  auto refined = [](const nlohmann::json& r) {
    return r["hierarchical"]["links"].get<long long>() +
           r["hierarchical"]["links_carrying_nothing_dropped"].get<long long>();
  };
  EXPECT_EQ(refined(gathered), refined(plain));
  EXPECT_GT(gathered["hierarchical"]["links_carrying_nothing_dropped"].get<long long>(), 0);
  EXPECT_EQ(plain["hierarchical"]["links_carrying_nothing_dropped"].get<long long>(), 0);
  // What the links carry: the same refinement and radiosities, so the same
  // power; without the final gather the links that carry nothing stay,
  // among those under an eighth of a threshold.
  EXPECT_NEAR(gathered["hierarchical"]["links_carried_thresholds"].get<double>(),
              plain["hierarchical"]["links_carried_thresholds"].get<double>(),
              1e-9 * plain["hierarchical"]["links_carried_thresholds"].get<double>());
  EXPECT_GT(gathered["hierarchical"]["links_carried_thresholds"].get<double>(), 0);
  EXPECT_EQ(plain["hierarchical"]["links_under_an_eighth"].get<long long>(),
            gathered["hierarchical"]["links_under_an_eighth"].get<long long>() +
                gathered["hierarchical"]["links_carrying_nothing_dropped"].get<long long>());
  // BF alone splits the smooth links too.
  const auto bf =
      report_of("--solver hierarchical --epsilon 1e-4 --min-area 1e-4 --no-smooth-links");
  EXPECT_GT(refined(bf), refined(gathered));
}

// --max-links: past the budget the solve stays at a coarser epsilon and
// says so, on stderr, in the summary and in the report.
TEST(Cli, LinkBudgetIsReportedWhereItHoldsTheRefinement) {
  test::TempDir dir;
  const auto r = run_cli("solve cornell --epsilon 1e-4 --min-area 1e-4 --max-links 20000 -o " +
                         dir.file("c.ply") + " --report " + dir.file("r.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("radiosity: warning: cornell: refined to --epsilon"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("(held by --max-links)"), std::string::npos) << r.output;
  const nlohmann::json h = read_report(dir.file("r.json"))["hierarchical"];
  EXPECT_TRUE(h["link_budget_reached"].get<bool>());
  EXPECT_GT(h["epsilon"].get<double>(), 1e-4);
  const auto free =
      run_cli("solve cornell -q --epsilon 1e-4 --min-area 1e-4 --report " + dir.file("r.json"));
  ASSERT_EQ(free.exit_code, 0) << free.output;
  const nlohmann::json g = read_report(dir.file("r.json"))["hierarchical"];
  EXPECT_FALSE(g["link_budget_reached"].get<bool>());
  EXPECT_EQ(g["epsilon"].get<double>(), 1e-4);
}

// Where a whole step of 4 in epsilon would pass the budget, a half step
// that would not is taken, and it is the last: the Cornell box from 1.6e-4
// (72,852 links) goes to 8e-5 under a budget of 150,000, and stays at
// 1.6e-4 under 20,000 (the half step predicted past it).
TEST(Cli, ALastHalfStepTakesTheRefinementAsFarAsTheBudgetAllows) {
  test::TempDir dir;
  auto held_at = [&](int max_links) {
    const auto r = run_cli("solve cornell -q --epsilon 1e-5 --min-area 1e-4 --max-links " +
                           std::to_string(max_links) + " --report " + dir.file("r.json"));
    EXPECT_EQ(r.exit_code, 0) << r.output;
    const nlohmann::json report = read_report(dir.file("r.json"));
    EXPECT_TRUE(report["hierarchical"]["link_budget_reached"].get<bool>()) << max_links;
    // Steps from the target: 1e-5 * 4^steps.
    return std::pair{
        std::log(report["hierarchical"]["epsilon"].get<double>() / 1e-5) / std::log(4.0),
        report["links"].get<int>()};
  };
  // (The first passes, at the coarsest epsilon, are not held to the budget.)
  const auto [half, half_links] = held_at(150'000);
  const auto [whole, whole_links] = held_at(20'000);
  EXPECT_LE(half_links, 150'000);
  EXPECT_GT(half_links, whole_links);
  EXPECT_NEAR(half, std::round(half - 0.5) + 0.5, 1e-9) << "not half a step";
  EXPECT_NEAR(whole, std::round(whole), 1e-9);
  EXPECT_NEAR(half, whole - 0.5, 1e-9);
}

// bench --scaling: measured rows per thread count and stage, and the
// predicted ones for 1-64 workers from a 1-thread trace (a small scene, so
// the test is quick): every stage and the total, never slower with more
// workers (list scheduling of independent chunks), and the SVG.
TEST(Cli, BenchScalingPrintsMeasuredAndPredictedTimes) {
  test::TempDir dir;
  // A lamp over a floor, 1 m apart.
  dir.write("s.obj",
            "mtllib s.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.4 0.4 1\nv 0.6 0.4 1\n"
            "v 0.6 0.6 1\nv 0.4 0.6 1\nusemtl floor\nf 1 2 3 4\nusemtl lamp\nf 5 8 7 6\n");
  dir.write("s.mtl", "newmtl floor\nKd 0.5 0.5 0.5\nnewmtl lamp\nKd 0 0 0\nKe 10 10 10\n");
  const auto r =
      run_cli("bench " + dir.file("s.obj") + " --scaling --threads 2 --out " + dir.file("b"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream in(dir.file("b/scaling.csv"));
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "kind,threads,stage,seconds,speedup,efficiency,identical,measured_seconds");
  std::map<std::string, std::vector<double>> predicted;
  std::map<std::string, int> measured;
  while (std::getline(in, line)) {
    std::vector<std::string> f;
    std::stringstream fields(line);
    for (std::string x; std::getline(fields, x, ',');) f.push_back(x);
    ASSERT_GE(f.size(), 4u) << line;
    if (f[0] == "measured") {
      ++measured[f[2]];
      EXPECT_EQ(f[6], "1") << line;  // bitwise the same radiosity as on 1 thread
    } else {
      predicted[f[2]].push_back(std::stod(f[3]));
    }
  }
  for (const char* stage : {"mesh", "form_factors", "solve", "render", "total"}) {
    EXPECT_EQ(measured[stage], 2) << stage;           // 1 and 2 threads
    ASSERT_EQ(predicted[stage].size(), 7u) << stage;  // 1, 2, 4, ..., 64 workers
    for (std::size_t k = 1; k < 7; ++k) EXPECT_LE(predicted[stage][k], predicted[stage][k - 1]);
    EXPECT_GT(predicted[stage][0], 0) << stage;
  }
  std::ifstream svg(dir.file("b/scaling.svg"));
  std::stringstream text;
  text << svg.rdbuf();
  EXPECT_NE(text.str().find("<polyline"), std::string::npos);
  EXPECT_NE(text.str().find("</svg>"), std::string::npos);
}

// The written .glb opened by Blender's own glTF importer, headless, where
// Blender is installed (CI installs nothing for it): one mesh object per
// surface, each with its vertex colours, and the colours Blender holds are
// the file's COLOR_0 (per face corner, linear).
TEST(Cli, BlenderImportsTheWrittenGlbWithItsVertexColours) {
  if (std::system("command -v blender > /dev/null 2>&1") != 0)
    GTEST_SKIP() << "Blender is not installed; the import check needs it";
  test::TempDir dir;
  const auto r = run_cli("solve cornell -q --max-edge 60 -o " + dir.file("c.glb"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  tinygltf::TinyGLTF loader;
  tinygltf::Model m;
  std::string err, warn;
  ASSERT_TRUE(loader.LoadBinaryFromFile(&m, &err, &warn, dir.file("c.glb"))) << err;
  std::size_t corners = 0;
  double sum[3] = {0, 0, 0};
  for (const auto& mesh : m.meshes) {
    const auto& p = mesh.primitives.at(0);
    const auto& colours = m.accessors[static_cast<std::size_t>(p.attributes.at("COLOR_0"))];
    const auto& indices = m.accessors[static_cast<std::size_t>(p.indices)];
    const auto* c = reinterpret_cast<const float*>(
        m.buffers[0].data.data() +
        m.bufferViews[static_cast<std::size_t>(colours.bufferView)].byteOffset);
    const auto* index = reinterpret_cast<const std::uint32_t*>(
        m.buffers[0].data.data() +
        m.bufferViews[static_cast<std::size_t>(indices.bufferView)].byteOffset);
    for (std::size_t i = 0; i < indices.count; ++i)
      for (int k = 0; k < 3; ++k) sum[k] += c[3 * index[i] + static_cast<std::size_t>(k)];
    corners += indices.count;
  }
  const std::string command = "blender -b --factory-startup --python " +
                              std::string(RADIOSITY_SOURCE_DIR) +
                              "/tests/apps/blender_import.py -- " + dir.file("c.glb") + " 2>&1";
  FILE* pipe = popen(command.c_str(), "r");
  ASSERT_NE(pipe, nullptr);
  std::string output;
  char buffer[4096];
  while (fgets(buffer, sizeof buffer, pipe)) output += buffer;
  pclose(pipe);
  const std::size_t at = output.find("RADIOSITY_IMPORT");
  ASSERT_NE(at, std::string::npos) << output;
  std::size_t objects = 0, coloured = 0, values = 0;
  double mean[3] = {0, 0, 0};
  ASSERT_EQ(std::sscanf(output.c_str() + at,
                        "RADIOSITY_IMPORT objects=%zu coloured=%zu values=%zu mean=%lf %lf %lf",
                        &objects, &coloured, &values, &mean[0], &mean[1], &mean[2]),
            6)
      << output.substr(at);
  EXPECT_EQ(objects, m.nodes.size());
  EXPECT_EQ(coloured, objects);
  EXPECT_EQ(values, corners);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(mean[k], sum[k] / static_cast<double>(corners), 1e-3);
}

struct BadCase {
  std::string name, obj, mtl, extra_args, expected;
};

// Every bad input: one line "radiosity: error: ..." naming the file, exit
// code 2, and no output file left behind.
TEST(Cli, BadInputsGiveOneLineErrorsAndNoFiles) {
  const std::vector<BadCase> cases = {
      {"nan", "v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n", "", "", "scene.obj:3"},
      {"index", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 9\n", "", "", "scene.obj:4"},
      {"empty", "", "", "", "empty"},
      {"reflectance", "mtllib scene.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nusemtl a\nf 1 2 3\n",
       "newmtl a\nKd 1.01 0.5 0.5\nKe 1 1 1\n", "", "scene.mtl:2"},
      {"solver", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n", "", "--solver magic", "unknown solver"},
      {"extension", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n", "", "--image out.gif", "out.gif"},
      {"variation", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n", "", "--adaptive --variation 0",
       "--variation"},
      {"full-rows-budget", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n", "",
       "--adaptive --solver gauss-seidel --max-patches 50000", "--max-patches"},
      {"budget", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n", "", "--adaptive --max-patches 0",
       "--max-patches"},
      {"leaf-growth", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n", "", "--adaptive --leaf-growth 0.5",
       "--leaf-growth"},
      {"link-budget", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n", "", "--max-links -1", "--max-links"},
  };
  for (const BadCase& c : cases) {
    test::TempDir dir;
    dir.write("scene.obj", c.obj);
    if (!c.mtl.empty()) dir.write("scene.mtl", c.mtl);
    const std::size_t before = dir.entries();
    const auto r = run_cli("solve " + dir.file("scene.obj") + " -o " + dir.file("out.ply") + " " +
                           c.extra_args);
    EXPECT_EQ(r.exit_code, 2) << c.name << ": " << r.output;
    EXPECT_EQ(r.output.rfind("radiosity: error: ", 0), 0u) << c.name << ": " << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << c.name << ": " << r.output;
    EXPECT_NE(r.output.find(c.expected), std::string::npos) << c.name << ": " << r.output;
    EXPECT_EQ(dir.entries(), before) << c.name << ": an output file was left";
  }
  const auto missing = run_cli("solve /no/such/scene.obj");
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_NE(missing.output.find("/no/such/scene.obj"), std::string::npos);
  const auto usage = run_cli("solve cornell --no-such-option");
  EXPECT_EQ(usage.exit_code, 2);
  EXPECT_EQ(usage.output.rfind("radiosity: error: ", 0), 0u);
}

TEST(Cli, MeshRefinesAdaptivelyAndReportsEachPass) {
  test::TempDir dir;
  const auto r = run_cli("mesh cornell -o " + dir.file("m.ply") + " --max-patches 2500 --report " +
                         dir.file("m.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("pass 1:"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("pass 2:"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("marked"), std::string::npos) << r.output;
  EXPECT_EQ(dir.entries(), 2u);
  const nlohmann::json report = read_report(dir.file("m.json"));
  ASSERT_GE(report["adaptive_passes"].size(), 2u);
  const auto& passes = report["adaptive_passes"];
  EXPECT_GT(passes[1]["patches"].get<int>(), passes[0]["patches"].get<int>());
  EXPECT_LE(report["patches"].get<int>(), 2500);
  EXPECT_EQ(report["patches"].get<int>(), passes.back()["patches"].get<int>());
  // The mesh command needs an output; `solve --adaptive` runs the same loop.
  EXPECT_EQ(run_cli("mesh cornell").exit_code, 2);
  const auto solve =
      run_cli("solve cornell --adaptive --max-patches 1500 -q -o " + dir.file("s.ply"));
  EXPECT_EQ(solve.exit_code, 0) << solve.output;
}

TEST(Cli, MeshWithTheHierarchicalSolverReportsTopElementsAndLeaves) {
  test::TempDir dir;
  const auto r =
      run_cli("mesh cornell --solver hierarchical --epsilon 2e-5 --max-patches 2000 -o " +
              dir.file("m.ply") + " --report " + dir.file("m.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("leaves)"), std::string::npos) << r.output;
  const nlohmann::json report = read_report(dir.file("m.json"));
  const auto& passes = report["adaptive_passes"];
  ASSERT_GE(passes.size(), 2u);
  EXPECT_LE(passes.back()["patches"].get<int>(), 2000);
  // The leaves refine the top elements; the hierarchy's own counts agree.
  EXPECT_GE(passes.back()["leaves"].get<int>(), passes.back()["patches"].get<int>());
  EXPECT_EQ(report["hierarchical"]["top_elements"].get<int>(), passes.back()["patches"].get<int>());
  EXPECT_EQ(report["hierarchical"]["leaves"].get<int>(), passes.back()["leaves"].get<int>());
}

// With the hierarchical solver `solve --adaptive` refines the hierarchy's
// leaves over fixed top elements, within --leaf-growth of the uniform solve.
TEST(Cli, SolveAdaptiveRefinesTheHierarchysLeaves) {
  test::TempDir dir;
  const auto r = run_cli(
      "solve cornell --adaptive --epsilon 2e-5 --min-area 2e-5 --max-passes 3 --leaf-growth 1.5 "
      "--max-patches 900 -o " +
      dir.file("m.ply") + " --report " + dir.file("m.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("leaves,"), std::string::npos) << r.output;
  // A patch budget is for full rows and --remesh: said, not silently ignored.
  EXPECT_NE(r.output.find("warning: --max-patches"), std::string::npos) << r.output;
  const nlohmann::json report = read_report(dir.file("m.json"));
  const auto& passes = report["adaptive_passes"];
  ASSERT_GE(passes.size(), 2u);
  const int top = report["hierarchical"]["top_elements"].get<int>();
  const int first = passes.front()["leaves"].get<int>(), last = passes.back()["leaves"].get<int>();
  for (const auto& pass : passes) EXPECT_EQ(pass["patches"].get<int>(), top);
  EXPECT_GT(passes.front()["marked"].get<int>(), 0);
  EXPECT_GT(last, first);
  // About four leaves per marked leaf are counted against the budget.
  EXPECT_LT(last, 2 * first) << first << " -> " << last;
  EXPECT_EQ(report["hierarchical"]["leaves"].get<int>(), last);
}

// The bench writes its curves and, per reference point, each case's value
// beside the reference's (where the error of a curve comes from).
TEST(Cli, BenchWritesResultsAndPerPointValues) {
  test::TempDir dir;
  const auto r = run_cli(
      "bench cornell --quick --methods hierarchical --points 12 "
      "--reference-samples 64 --out " +
      dir.path());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream results(dir.file("results.csv")), points(dir.file("points.csv"));
  ASSERT_TRUE(results && points);
  std::string header, line;
  std::getline(points, header);
  EXPECT_EQ(header.rfind("x,y,z,nx,ny,nz,surface,reference,reference_stderr,hierarchical:eps=", 0),
            0u)
      << header;
  EXPECT_NE(header.find(":smooth"), std::string::npos) << header;
  int rows = 0, lines_in_results = 0;
  while (std::getline(points, line)) {
    ++rows;
    // 9 leading columns and two values per case (flat and smooth; two
    // quick hierarchical cases).
    EXPECT_EQ(std::count(line.begin(), line.end(), ','), 12) << line;
    EXPECT_EQ(line.find("nan"), std::string::npos) << line;
  }
  EXPECT_EQ(rows, 12);
  std::getline(results, header);
  EXPECT_NE(header.find(",rms_rel_error,"), std::string::npos) << header;
  EXPECT_NE(header.find(",smooth_rms_rel_error,"), std::string::npos) << header;
  while (std::getline(results, line)) ++lines_in_results;
  EXPECT_EQ(lines_in_results, 2);
  const auto bad = run_cli("bench cornell --adaptive-epsilon 2 --out " + dir.file("x"));
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.output.find("--adaptive-epsilon"), std::string::npos) << bad.output;
}

TEST(Cli, SceneWithoutEmittersSolvesToZeroWithAWarning) {
  test::TempDir dir;
  dir.write("scene.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n");
  const auto r = run_cli("solve " + dir.file("scene.obj") + " -o " + dir.file("out.ply"));
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("warning"), std::string::npos);
  EXPECT_NE(r.output.find("no emitter"), std::string::npos);
}

}  // namespace
}  // namespace rad
