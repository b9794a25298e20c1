// client/table.h: CSV and JSON as scripts read them. Numbers keep the shortest text that reads
// back as the same double, whole numbers are JSON integers, empty cells are null / empty, and
// text that is not a number stays a string.
#include "client/table.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>

namespace granrheo::client {
namespace {

TEST(FormatExact, IsTheShortestTextThatReadsBackTheSameDouble) {
  const std::vector<std::pair<double, std::string>> cases{
      {4.876, "4.876"},
      {0.1, "0.1"},
      {1.0 / 3.0, "0.3333333333333333"},
      {0.1 + 0.2, "0.30000000000000004"},
      {1e-5, "1e-05"},
      {2.0, "2"},
      {-0.0, "-0"},
      {std::numeric_limits<double>::denorm_min(), "5e-324"},
      {std::numeric_limits<double>::max(), "1.7976931348623157e+308"},
  };
  for (const auto& [value, text] : cases) {
    EXPECT_EQ(format_exact(value), text);
    EXPECT_EQ(std::strtod(format_exact(value).c_str(), nullptr), value) << text;
  }
}

Table sample_table() {
  Table table({"cycle", "storage_modulus", "loss_modulus_se", "name", "reversible", "huge"});
  table.add_row({"1", format_exact(4.876), "", "mu=0.5", "true", format_exact(1e20)});
  table.add_row({"-2", format_exact(0.1 + 0.2), format_exact(2.0), "3a", "false", "-0"});
  return table;
}

TEST(TableJson, WholeNumbersAreIntegersAndOtherNumbersKeepTheirShortestText) {
  std::ostringstream out;
  sample_table().write_json(out);
  const std::string text = out.str();
  EXPECT_NE(text.find("\"cycle\": 1,"), std::string::npos) << text;
  EXPECT_NE(text.find("\"cycle\": -2,"), std::string::npos) << text;
  EXPECT_NE(text.find("\"loss_modulus_se\": 2,"), std::string::npos) << text;
  EXPECT_NE(text.find("\"storage_modulus\": 4.876\n"), std::string::npos) << text;
  EXPECT_NE(text.find("\"storage_modulus\": 0.30000000000000004\n"), std::string::npos) << text;
  const nlohmann::json rows = nlohmann::json::parse(text);
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_TRUE(rows[0]["cycle"].is_number_integer());
  EXPECT_TRUE(rows[0]["storage_modulus"].is_number_float());
  EXPECT_EQ(rows[0]["storage_modulus"].get<double>(), 4.876);
  EXPECT_TRUE(rows[0]["loss_modulus_se"].is_null());
  EXPECT_TRUE(rows[1]["loss_modulus_se"].is_number_integer());
  EXPECT_EQ(rows[0]["name"], "mu=0.5");
  EXPECT_EQ(rows[1]["name"], "3a");
  EXPECT_EQ(rows[0]["reversible"], true);
  // 1e+20 is past 64-bit integers' text form: a double; "-0" keeps its sign as a double.
  EXPECT_TRUE(rows[0]["huge"].is_number_float());
  EXPECT_EQ(rows[0]["huge"].get<double>(), 1e20);
  EXPECT_TRUE(rows[1]["huge"].is_number_float());
  EXPECT_TRUE(std::signbit(rows[1]["huge"].get<double>()));
}

// An id or a name that reads as a number stays a string in JSON (a random 16-hex-digit sweep
// id is all decimal digits once in ~1850), and a number column next to it is still a number.
TEST(TableJson, IdsAndNamesStayStringsWhateverTheirCharacters) {
  Table table({"sweep_id", "name", "worker", "jobs_done", "state"});
  table.add_row({"8123456789012345", "2024", "1e5", "3", ""});
  const nlohmann::json row = table.to_json()[0];
  EXPECT_EQ(row["sweep_id"], "8123456789012345");
  EXPECT_EQ(row["name"], "2024");
  EXPECT_EQ(row["worker"], "1e5");
  EXPECT_EQ(row["jobs_done"], 3);
  EXPECT_TRUE(row["state"].is_null()) << "an empty cell is no value, text column or not";
}

TEST(TableCsv, CellsAreWrittenAsGivenWithEmptyForNoValue) {
  std::ostringstream out;
  sample_table().write_csv(out);
  EXPECT_EQ(out.str(),
            "cycle,storage_modulus,loss_modulus_se,name,reversible,huge\n"
            "1,4.876,,mu=0.5,true,1e+20\n"
            "-2,0.30000000000000004,2,3a,false,-0\n");
}

}  // namespace
}  // namespace granrheo::client
