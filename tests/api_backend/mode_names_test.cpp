// The daemon's modes are the ones its API document and its dashboard name: a mode added to
// common/mode.hpp (docs/DEVELOPING.md, "A controller and the mode that drives it") fails here
// until api/openapi.json's enums and the dashboard's mode select say it too.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "common/mode.hpp"
#include "support/build_paths.hpp"

namespace qbeam::daemon {
namespace {

std::string slurp(const std::string& relative) {
  std::ifstream in(test::source_dir() + "/" + relative);
  EXPECT_TRUE(in) << relative;
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

std::vector<std::string> names(std::span<const std::string_view> modes) {
  return {modes.begin(), modes.end()};
}

std::vector<std::string> mode_enum(const nlohmann::json& doc, const char* schema) {
  return doc.at("components").at("schemas").at(schema).at("properties").at("mode").at("enum");
}

TEST(ModeNames, TheApiDocumentNamesEveryModeWhereAModeIsGivenOrShown) {
  const auto doc = nlohmann::json::parse(slurp("api/openapi.json"));
  EXPECT_EQ(mode_enum(doc, "Status"), names(kModeNames));
  EXPECT_EQ(mode_enum(doc, "TelemetrySample"), names(kModeNames));
  EXPECT_EQ(mode_enum(doc, "ModeRequest"), names(choice_names(Mode{})));  // identify is not asked
}

TEST(ModeNames, TheDashboardOffersEveryModeARequestMayAskFor) {
  const std::string page = slurp("web/src/index.html");
  const auto select = page.find("<select id=\"mode-select\">");
  ASSERT_NE(select, std::string::npos);
  const std::string options = page.substr(select, page.find("</select>", select) - select);
  std::vector<std::string> offered;
  const std::regex option("<option>([a-z]+)</option>");
  for (std::sregex_iterator it(options.begin(), options.end(), option), end; it != end; ++it) {
    offered.push_back((*it)[1]);
  }
  EXPECT_EQ(offered, names(choice_names(Mode{})));
}

}  // namespace
}  // namespace qbeam::daemon
