// `dolsim reproduce --scale 0.1` end to end (label validation): every thesis experiment at a tenth
// of the thesis's instances (4-5 per cell; 503 runs) through a private dolsimd, then the rows of
// the fidelity sheet that are stable at that scale.
//
// Which rows: those whose verdict at a tenth of the instances rests on a wide margin, so that it is
// the verdict at full scale, measured on this run (fidelity.md of `dolsim reproduce --scale 0.1`):
//   - Table 4.4's control model (always out): alpha 0.956 and beta 0.978 against 0.97 and 0.95
//     (95 % intervals +-0.05 inside the 0.10 tolerance), nu at the centre 0.97 x the thesis's;
//   - Sec. 5.6.3 footnotes 9 and 10: the rules' efficiencies differ (Friedman p 3e-11) and ALLIANCE
//     is the most efficient (permutation p 0.002, 0.001);
//   - Table 4.6's trend (Page's test, p 2e-4) and Fig. 4.16's rise of the foragers after the
//     change (p <= 6e-4 in every group size).
// Left out, although evaluated: VD's Table 4.4 values (its beta is 0.098 from the thesis's, its nu
// 1.17 x: the verdict could go either way), claims of "no difference" (they hold more easily with
// fewer runs), counts from single cells (Fig. 4.11, footnote 11: 16-40 robot-runs here), and the
// Ch. 5 slopes and Ch. 6 timing (docs/fidelity.md explains where they differ from the thesis).
// A run takes about 300 s of CPU (3-4 min on two free cores).
// The specs' seeds are fixed, so the run is deterministic.
#include <gtest/gtest.h>

#include <set>
#include <string>

#include "tests/e2e/e2e_util.h"

namespace dolsim::e2e {
namespace {

TEST(ReproduceValidation, ScaleOneTenthWritesTheSheetAndTheStableRowsHold) {
  TempDir dir;
  const std::string out = dir.File("reproduce");
  const ProcessResult r = RunCli({"reproduce", "--scale", "0.1", "--out", out, "--workers", "2",
                                  "--no-figures", "--dolsimd", DolsimdPath()},
                                 /*timeout_s=*/2900);
  ASSERT_EQ(r.exit_code, kExitOk) << r.Describe();
  EXPECT_NE(r.out.find("fidelity: "), std::string::npos) << r.out;

  const std::optional<google::protobuf::Struct> sheet =
      ParseObject(ReadFileOrEmpty(out + "/fidelity.json"));
  ASSERT_TRUE(sheet.has_value());
  EXPECT_NE(ReadFileOrEmpty(out + "/fidelity.md").find("| row | thesis source |"), std::string::npos);
  const auto& rows = sheet->fields().at("rows").list_value();
  ASSERT_GE(rows.values_size(), 41);

  const std::set<std::string> stable = {
      "Table 4.4/ALWAYS_OUT/alpha", "Table 4.4/ALWAYS_OUT/beta", "Table 4.4/ALWAYS_OUT/gamma",
      "sec5.6.3/fn9",               "sec5.6.3/fn10",             "table4.6/trend",
      "fig4.16/bar1-to-bar2"};
  std::set<std::string> seen;
  for (const auto& v : rows.values()) {
    const auto& row = v.struct_value().fields();
    const std::string id = row.at("id").string_value();
    // Every experiment ran, so every row was evaluated.
    EXPECT_TRUE(row.at("evaluated").bool_value()) << id << ": " << row.at("note").string_value();
    if (stable.count(id)) {
      seen.insert(id);
      EXPECT_TRUE(row.at("holds").bool_value())
          << id << ": thesis " << row.at("thesis").string_value() << ", ours "
          << row.at("ours").string_value() << " (" << row.at("note").string_value() << ")";
    }
  }
  EXPECT_EQ(seen, stable);
}

}  // namespace
}  // namespace dolsim::e2e
