// `granrheo dashboard` in a real browser: a server and a worker run a sweep, the dashboard serves
// it, and Debian's headless chromium loads the page while the sweep is in progress. The DOM the
// page's script built (its data- attributes) must hold every finished grid point in the three
// plots with the server's values, each job in a state between the ones the server gave before
// and after the browser ran, and a live update (a later poll saw more cycles than the first).
//
// chromium is required (scripts/packages.txt): without it the test fails. GRANRHEO_CHROMIUM
// names another binary. With GRANRHEO_DASHBOARD_SCREENSHOT=PATH the test also writes a PNG of
// the page there (docs/figures/dashboard.png is made so).
#include <gtest/gtest.h>
#include <httplib.h>
#include <sys/stat.h>

#include <cstdlib>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>
#include <set>
#include <string>

#include "tests/e2e/harness.h"

namespace granrheo::e2e {
namespace {

std::string chromium_binary() {
  const char* named = std::getenv("GRANRHEO_CHROMIUM");
  return named ? named : "/usr/bin/chromium";
}

bool executable(const std::string& path) {
  struct stat info {};
  return stat(path.c_str(), &info) == 0 && (info.st_mode & S_IXUSR) != 0;
}

// The attributes name="value" of every element `tag` in `html` that has attribute `marker`.
std::vector<std::map<std::string, std::string>> elements_with(const std::string& html,
                                                              const std::string& tag,
                                                              const std::string& marker) {
  std::vector<std::map<std::string, std::string>> found;
  const std::regex element("<" + tag + "\\s([^>]*)>");
  const std::regex attribute("([a-zA-Z_:][-a-zA-Z0-9_:.]*)=\"([^\"]*)\"");
  for (auto it = std::sregex_iterator(html.begin(), html.end(), element);
       it != std::sregex_iterator(); ++it) {
    const std::string attributes = (*it)[1];
    std::map<std::string, std::string> values;
    for (auto a = std::sregex_iterator(attributes.begin(), attributes.end(), attribute);
         a != std::sregex_iterator(); ++a) {
      values[(*a)[1]] = (*a)[2];
    }
    if (values.count(marker) != 0) found.push_back(std::move(values));
  }
  return found;
}

// The plotted points of the SVG plot `name`: the text between <svg data-plot="name" and </svg>.
std::vector<std::map<std::string, std::string>> plot_points(const std::string& html,
                                                            const std::string& name) {
  const size_t start = html.find("data-plot=\"" + name + "\"");
  if (start == std::string::npos) return {};
  const size_t end = html.find("</svg>", start);
  return elements_with(html.substr(start, end - start), "circle", "data-value");
}

// A JSON value as the page writes it in an attribute: strings as they are, numbers (job ids)
// in their shortest form.
std::string attribute_text(const nlohmann::json& value) {
  return value.is_string() ? value.get<std::string>() : value.dump();
}

int state_rank(const std::string& state) {
  if (state == "queued") return 0;
  if (state == "leased") return 1;
  if (state == "done") return 2;
  return -1;
}

class DashboardBrowser : public ServiceTest {
 protected:
  // Starts `granrheo dashboard` on a free loopback port against the test's server; returns its
  // port once it says it listens, 0 (with a failure) when it does not within 30 s.
  int start_dashboard() {
    dashboard_ = std::make_unique<Process>(
        std::vector<std::string>{GRANRHEO_CLI_BINARY, "dashboard", "--listen", "127.0.0.1:0",
                                 "--server", server_address(), "--token-file", client_token_file_},
        folder_ + "/dashboard.log");
    const std::regex listening("granrheo dashboard: http://127\\.0\\.0\\.1:([0-9]+)/");
    std::smatch match;
    std::string log;
    const bool listens = wait_until(
        [&] {
          log = dashboard_->output();
          return std::regex_search(log, match, listening);
        },
        std::chrono::seconds(30));
    EXPECT_TRUE(listens) << log;
    return listens ? std::stoi(match[1]) : 0;
  }

  void TearDown() override {
    dashboard_.reset();  // killed before the scratch folder goes
    ServiceTest::TearDown();
  }

  std::unique_ptr<Process> dashboard_;

  nlohmann::json cli_json(const std::vector<std::string>& arguments) {
    const CommandResult result = cli(arguments);
    EXPECT_EQ(result.exit_code, 0) << result.err;
    return nlohmann::json::parse(result.out);
  }
};

TEST_F(DashboardBrowser, ShowsTheFinishedPointsAndTheJobStatesOfASweepInProgress) {
  const std::string chromium = chromium_binary();
  ASSERT_TRUE(executable(chromium))
      << chromium
      << " is missing: apt-get install -y --no-install-recommends chromium "
         "(scripts/packages.txt), or name the binary in GRANRHEO_CHROMIUM";
  start_server();
  // Six jobs of ~400 cycles each on one worker: tens of seconds, long enough to be caught
  // with some jobs done and others not.
  const CommandResult submitted =
      cli({"submit", "--name", "dashboard-test", "--mu", "0.1,1", "--gamma0", "0.01,0.03,0.1",
           "--N", "64", "--omega", "0.1", "--cycles", "400", "--trajectory-particles", "0,1"});
  ASSERT_EQ(submitted.exit_code, 0) << submitted.err;
  const std::string sweep = submitted.out.substr(0, submitted.out.find('\n'));
  start_worker("w1");
  nlohmann::json jobs_before;
  const auto done_count = [](const nlohmann::json& jobs) {
    int done = 0;
    for (const auto& job : jobs) done += job["state"] == "done" ? 1 : 0;
    return done;
  };
  ASSERT_TRUE(wait_until(
      [&] {
        jobs_before = cli_json({"jobs", sweep, "--format", "json"});
        return done_count(jobs_before) >= 2;
      },
      std::chrono::seconds(240)))
      << jobs_before.dump();
  ASSERT_LT(done_count(jobs_before), 6) << "the sweep ended before the browser could see it run";
  const nlohmann::json results_before = cli_json({"results", sweep, "--format", "json"});

  const int port = start_dashboard();
  ASSERT_NE(port, 0);
  const std::string url = "http://127.0.0.1:" + std::to_string(port) + "/?sweep=" + sweep;

  // Eight seconds of the page's own time: it polls once a second.
  const CommandResult browser = run_command(
      {chromium, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
       "--user-data-dir=" + folder_ + "/chromium", "--virtual-time-budget=8000", "--dump-dom", url},
      {}, "", std::chrono::seconds(120));
  ASSERT_EQ(browser.exit_code, 0) << browser.err;
  const nlohmann::json jobs_after = cli_json({"jobs", sweep, "--format", "json"});
  const std::string& dom = browser.out;
  {
    std::ofstream kept(folder_ + "/dashboard-dom.html");  // kept with the logs on failure
    kept << dom;
  }

  // The page polled more than once and one of its later polls saw cycles the first had not.
  const auto body = elements_with(dom, "body", "data-polls");
  ASSERT_EQ(body.size(), 1u) << dom;
  EXPECT_EQ(body[0].count("data-error"), 0u) << body[0].at("data-error");
  EXPECT_GE(std::stoi(body[0].at("data-polls")), 2) << dom;
  ASSERT_EQ(body[0].count("data-cycles-done"), 1u) << dom;
  EXPECT_GT(std::stol(body[0].at("data-cycles-done")),
            std::stol(body[0].at("data-first-cycles-done")))
      << "no live update: the sweep's cycles did not grow between the page's polls";

  // Every grid point finished before the browser ran is in each plot with the server's value
  // and standard error; no point is drawn for a grid point that had not finished after it.
  std::set<std::pair<double, double>> done_after;
  for (const auto& job : jobs_after) {
    if (job["state"] == "done")
      done_after.insert({job["mu"].get<double>(), job["gamma0"].get<double>()});
  }
  for (const std::string observable : {"storage_modulus", "loss_modulus", "loop_area"}) {
    const auto points = plot_points(dom, observable);
    std::map<std::pair<double, double>, std::map<std::string, std::string>> by_point;
    for (const auto& point : points) {
      const std::pair<double, double> key{std::stod(point.at("data-mu")),
                                          std::stod(point.at("data-gamma0"))};
      EXPECT_EQ(done_after.count(key), 1u)
          << observable << ": a point for mu " << key.first << ", gamma0 " << key.second
          << ", which had not finished";
      by_point[key] = point;
    }
    for (const auto& row : results_before) {
      if (row["samples"] != 1) continue;
      const std::pair<double, double> key{row["mu"].get<double>(), row["gamma0"].get<double>()};
      ASSERT_EQ(by_point.count(key), 1u)
          << observable << ": no point for finished mu " << key.first << ", gamma0 " << key.second;
      EXPECT_EQ(std::stod(by_point[key].at("data-value")), row[observable].get<double>())
          << observable;
      EXPECT_EQ(by_point[key].at("data-samples"), "1");
    }
  }

  // The job table: every job once, its state between what the server said before and after.
  const auto rows = elements_with(dom, "tr", "data-job-id");
  std::map<std::string, std::string> dom_state, dom_worker;
  for (const auto& row : rows) {
    dom_state[row.at("data-job-id")] = row.at("data-state");
    dom_worker[row.at("data-job-id")] = row.count("data-worker") ? row.at("data-worker") : "";
  }
  ASSERT_EQ(dom_state.size(), jobs_before.size()) << dom;
  bool any_unfinished = false;
  for (size_t i = 0; i < jobs_before.size(); ++i) {
    const std::string id = attribute_text(jobs_before[i]["job_id"]);
    ASSERT_EQ(attribute_text(jobs_after[i]["job_id"]), id);
    ASSERT_EQ(dom_state.count(id), 1u) << id << " is not in the job table";
    const int shown = state_rank(dom_state[id]);
    EXPECT_LE(state_rank(jobs_before[i]["state"]), shown) << id << ": " << dom_state[id];
    EXPECT_LE(shown, state_rank(jobs_after[i]["state"])) << id << ": " << dom_state[id];
    if (dom_state[id] == "leased") EXPECT_EQ(dom_worker[id], "w1") << id;
    any_unfinished |= dom_state[id] != "done";
  }
  EXPECT_TRUE(any_unfinished) << "the page showed the sweep finished: not caught in progress";
  // The sweep's row and the worker holding its job.
  const auto sweeps = elements_with(dom, "tr", "data-sweep-id");
  ASSERT_EQ(sweeps.size(), 1u) << dom;
  EXPECT_EQ(sweeps[0].at("data-sweep-id"), sweep);
  // The workers table: the one worker, as the server heard from it.
  bool worker_listed = false;
  for (const auto& row : elements_with(dom, "tr", "data-worker")) {
    if (!row.count("data-job-id")) worker_listed |= row.at("data-worker") == "w1";
  }
  EXPECT_TRUE(worker_listed) << "no row of the workers table names w1";

  if (const char* screenshot = std::getenv("GRANRHEO_DASHBOARD_SCREENSHOT")) {
    // The finished sweep, with a job chosen: its per-cycle series and trajectories. The page
    // stops after three polls (with it polling, chromium's --screenshot sometimes never ends).
    ASSERT_EQ(cli({"watch", sweep}).exit_code, 0);
    const std::string chosen = attribute_text(jobs_after[0]["job_id"]);
    const CommandResult shot =
        run_command({chromium, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                     "--hide-scrollbars", "--user-data-dir=" + folder_ + "/chromium-screenshot",
                     "--virtual-time-budget=4000", "--window-size=1180,1140",
                     std::string("--screenshot=") + screenshot, url + "&polls=3&job=" + chosen},
                    {}, "", std::chrono::seconds(120));
    EXPECT_EQ(shot.exit_code, 0) << shot.err;
  }
}

// The page carries the user's server access: a --listen beyond loopback is refused without
// --allow-remote, and a loopback dashboard answers only requests for a loopback Host (a page
// elsewhere reaching it through a name that resolves to 127.0.0.1 gets 403). No server is
// needed: the dashboard connects to it on the first poll.
TEST_F(DashboardBrowser, ServesLoopbackOnlyUnlessAllowed) {
  port_ = free_loopback_port();  // where no server listens
  const CommandResult refused = cli({"dashboard", "--listen", "0.0.0.0:0"});
  EXPECT_EQ(refused.exit_code, 2);
  EXPECT_NE(refused.err.find("--listen 0.0.0.0:0: not a loopback address"), std::string::npos)
      << refused.err;
  EXPECT_NE(refused.err.find("--allow-remote"), std::string::npos) << refused.err;
  const CommandResult bad_port = cli({"dashboard", "--listen", "127.0.0.1:70000"});
  EXPECT_EQ(bad_port.exit_code, 2);
  EXPECT_NE(bad_port.err.find("[0, 65535]"), std::string::npos) << bad_port.err;

  const int port = start_dashboard();
  ASSERT_NE(port, 0);
  httplib::Client http("127.0.0.1", port);
  const auto page = http.Get("/");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_NE(page->body.find("/dashboard.js"), std::string::npos);
  const auto foreign = http.Get("/api/sweeps", {{"Host", "rebound.example:8080"}});
  ASSERT_TRUE(foreign);
  EXPECT_EQ(foreign->status, 403);
  // A bad parameter is named; an unreachable server is a 502 with the CLI's message.
  const auto bad = http.Get("/api/cycles?sweep=s&mu=x&gamma0=0.1");
  ASSERT_TRUE(bad);
  EXPECT_EQ(bad->status, 400);
  EXPECT_NE(bad->body.find("parameter mu must be a number"), std::string::npos) << bad->body;
  const auto unreachable = http.Get("/api/sweeps");
  ASSERT_TRUE(unreachable);
  EXPECT_EQ(unreachable->status, 502);
  EXPECT_NE(unreachable->body.find("is the server running"), std::string::npos)
      << unreachable->body;
}

}  // namespace
}  // namespace granrheo::e2e
