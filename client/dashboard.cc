// granrheo dashboard: a local web page over the sweeps of one server. The dashboard is a client
// of the server like every other subcommand (its token stays in this process; the server gains
// no port) and serves, over HTTP on loopback, the page (client/dashboard/index.html and
// dashboard.js, compiled into the binary) and the JSON and CSV the page reads.
//
// The page polls the JSON endpoints about once a second and every poll becomes unary calls to
// the server (ListSweeps, GetSweep, Results, ListJobs, Cycles, Trajectories): the page shows
// more than the Watch stream carries (Watch streams one sweep's SweepStatus; the plots need
// Results, the job table ListJobs), and polling keeps the dashboard stateless, so a closed tab
// costs the server nothing.
#include <httplib.h>

#include <CLI/CLI.hpp>
#include <charconv>
#include <cstdio>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "client/commands.h"
#include "client/dashboard_assets.h"
#include "client/service_commands.h"
#include "common/stop_signals.h"

namespace granrheo::client {
namespace {

struct DashboardFlags {
  ConnectionFlags connection;
  std::string listen = "127.0.0.1:8080";
  bool allow_remote = false;
};

struct ListenAddress {
  std::string host;  // without IPv6 brackets
  int port = 0;      // 0: any free port
};

// Empty when `listen` is host:port with a port in [0, 65535] (0: any free port), else why not.
std::string listen_problem(const std::string& listen) {
  const size_t colon = listen.rfind(':');
  if (colon == std::string::npos || colon == 0 ||
      (listen.rfind(']') != std::string::npos && colon < listen.rfind(']'))) {
    return "'" + listen + "' is not host:port (e.g. 127.0.0.1:8080)";
  }
  const std::string port = listen.substr(colon + 1);
  int number = -1;
  const auto [end, error] = std::from_chars(port.data(), port.data() + port.size(), number);
  if (port.empty() || error != std::errc() || end != port.data() + port.size() || number < 0 ||
      number > 65535) {
    return "the port of '" + listen + "' must be a number in [0, 65535] (0: any free port)";
  }
  return "";
}

ListenAddress parse_listen(const std::string& listen) {
  const size_t colon = listen.rfind(':');
  ListenAddress address{listen.substr(0, colon), std::stoi(listen.substr(colon + 1))};
  if (address.host.size() > 1 && address.host.front() == '[' && address.host.back() == ']') {
    address.host = address.host.substr(1, address.host.size() - 2);
  }
  return address;
}

bool is_loopback_host(const std::string& host) {
  return host == "localhost" || host == "::1" || host.rfind("127.", 0) == 0;
}

// The host part of an HTTP Host header ("127.0.0.1:8080", "[::1]:8080", "localhost").
std::string host_of_header(const std::string& header) {
  if (!header.empty() && header.front() == '[') {
    const size_t close = header.find(']');
    return close == std::string::npos ? header : header.substr(1, close - 1);
  }
  return header.substr(0, header.find(':'));
}

std::string table_json(const Table& table) {
  std::ostringstream out;
  table.write_json(out);
  return out.str();
}

// The table as write_json writes it, but names and ids always as strings (write_json makes a
// number of any cell that reads as one, as an id of digits would).
nlohmann::json table_value(const Table& table) {
  static const std::set<std::string> text_columns{"sweep_id",    "name",        "job_id", "worker",
                                                  "sweeps",      "error",       "phase",  "state",
                                                  "last_update", "last_contact"};
  nlohmann::json rows = nlohmann::json::parse(table_json(table));
  for (size_t row = 0; row < table.rows().size(); ++row) {
    for (size_t column = 0; column < table.columns().size(); ++column) {
      const std::string& name = table.columns()[column];
      if (text_columns.count(name) != 0) rows[row][name] = table.rows()[row][column];
    }
  }
  return rows;
}

// A bad query parameter: answered 400 with the message.
struct BadRequest {
  std::string message;
};

double number_parameter(const httplib::Request& request, const std::string& name) {
  if (!request.has_param(name.c_str())) throw BadRequest{"missing parameter " + name};
  const std::string text = request.get_param_value(name.c_str());
  double value = 0.0;
  const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (text.empty() || error != std::errc() || end != text.data() + text.size()) {
    throw BadRequest{"parameter " + name + " must be a number, not '" + text + "'"};
  }
  return value;
}

std::string sweep_parameter(const httplib::Request& request) {
  const std::string sweep = request.get_param_value("sweep");
  if (sweep.empty()) throw BadRequest{"missing parameter sweep (a sweep id, prefix or name)"};
  return sweep;
}

// The job that the parameters sweep, mu, gamma0 and optional sample, omega, phi name.
template <class Request>
Request job_request(const httplib::Request& http) {
  Request request;
  request.set_sweep_id(sweep_parameter(http));
  request.set_mu(number_parameter(http, "mu"));
  request.set_gamma0(number_parameter(http, "gamma0"));
  if (http.has_param("sample")) {
    const double sample = number_parameter(http, "sample");
    if (sample < 0 || sample != static_cast<int>(sample)) {
      throw BadRequest{"parameter sample must be a whole number >= 0"};
    }
    request.set_sample(static_cast<int>(sample));
  }
  if (http.has_param("omega")) request.set_omega(number_parameter(http, "omega"));
  if (http.has_param("phi")) request.set_phi(number_parameter(http, "phi"));
  return request;
}

// One row per worker the server has heard from (ListSweeps' workers: since it started, or
// holding a lease): how many jobs it holds, of which sweeps, and its last contact (a lease call
// or a report under its lease).
Table workers_table(const v1::ListSweepsResponse& sweeps) {
  std::map<std::string, std::set<std::string>> sweeps_of;
  for (const v1::SweepStatus& sweep : sweeps.sweeps()) {
    for (const v1::WorkerInfo& worker : sweep.workers()) {
      sweeps_of[worker.worker_id()].insert(sweep.name().empty() ? sweep.sweep_id() : sweep.name());
    }
  }
  Table table({"worker", "jobs_leased", "sweeps", "last_contact", "last_contact_unix_ms"});
  for (const v1::WorkerInfo& worker : sweeps.workers()) {
    std::string sweep_names;
    for (const std::string& sweep : sweeps_of[worker.worker_id()]) {
      sweep_names += (sweep_names.empty() ? "" : " ") + sweep;
    }
    table.add_row({worker.worker_id(), std::to_string(worker.job_ids_size()), sweep_names,
                   format_utc_time(worker.last_contact_unix_ms()),
                   std::to_string(worker.last_contact_unix_ms())});
  }
  return table;
}

// Answers with the table as JSON, or as a CSV download `name`.csv when format=csv.
void reply_table(const httplib::Request& request, httplib::Response& response, const Table& table,
                 const std::string& name) {
  if (request.get_param_value("format") == "csv") {
    std::ostringstream out;
    table.write_csv(out);
    response.set_header("Content-Disposition", "attachment; filename=\"" + name + ".csv\"");
    response.set_content(out.str(), "text/csv; charset=utf-8");
  } else {
    response.set_content(table_json(table), "application/json");
  }
}

// Runs `handler`, turning a bad parameter into 400 and a failed call into 502, each with
// {"error": message}.
void guarded(httplib::Response& response, const std::function<void()>& handler) {
  try {
    handler();
  } catch (const BadRequest& error) {
    response.status = 400;
    response.set_content(nlohmann::json{{"error", error.message}}.dump(), "application/json");
  } catch (const std::exception& error) {
    response.status = 502;
    response.set_content(nlohmann::json{{"error", error.what()}}.dump(), "application/json");
  }
}

void serve(const DashboardFlags& flags) {
  const ListenAddress listen = parse_listen(flags.listen);
  if (!flags.allow_remote && !is_loopback_host(listen.host)) {
    throw CommandError(kExitUsage,
                       "--listen " + flags.listen +
                           ": not a loopback address (127.0.0.1, ::1, localhost); the page "
                           "carries your access to the server, so serving it beyond this "
                           "machine needs --allow-remote");
  }
  // Before gRPC starts its threads: only the watcher sees Ctrl-C.
  const sigset_t signals = common::block_stop_signals();
  ServiceConnection connection(flags.connection);
  httplib::Server http;
  // A page on another site could reach a loopback dashboard through a name that resolves to
  // 127.0.0.1 (DNS rebinding): unless --allow-remote, only loopback Host headers are served.
  if (!flags.allow_remote) {
    http.set_pre_routing_handler([](const httplib::Request& request, httplib::Response& response) {
      if (is_loopback_host(host_of_header(request.get_header_value("Host")))) {
        return httplib::Server::HandlerResponse::Unhandled;
      }
      response.status = 403;
      response.set_content("granrheo dashboard: only loopback Host headers are served\n",
                           "text/plain");
      return httplib::Server::HandlerResponse::Handled;
    });
  }
  http.Get("/", [](const httplib::Request&, httplib::Response& response) {
    response.set_content(kDashboardHtml, "text/html; charset=utf-8");
  });
  http.Get("/dashboard.js", [](const httplib::Request&, httplib::Response& response) {
    response.set_content(kDashboardJs, "text/javascript; charset=utf-8");
  });
  // Every sweep (status table) and the workers holding leases.
  http.Get("/api/sweeps", [&](const httplib::Request& request, httplib::Response& response) {
    guarded(response, [&] {
      v1::ListSweepsResponse sweeps;
      check_rpc(connection.stub().ListSweeps(connection.unary_context().get(), {}, &sweeps),
                "status");
      std::vector<const v1::SweepStatus*> rows;
      for (const v1::SweepStatus& sweep : sweeps.sweeps()) rows.push_back(&sweep);
      if (request.has_param("format")) {
        reply_table(request, response, status_table(rows, false), "sweeps");
        return;
      }
      const nlohmann::json body{{"sweeps", table_value(status_table(rows, false))},
                                {"workers", table_value(workers_table(sweeps))}};
      response.set_content(body.dump(), "application/json");
    });
  });
  http.Get("/api/workers", [&](const httplib::Request& request, httplib::Response& response) {
    guarded(response, [&] {
      v1::ListSweepsResponse sweeps;
      check_rpc(connection.stub().ListSweeps(connection.unary_context().get(), {}, &sweeps),
                "status");
      reply_table(request, response, workers_table(sweeps), "workers");
    });
  });
  // One sweep: its status, its results (the rows of `granrheo results --format json`) and
  // its jobs (`granrheo jobs --format json`).
  http.Get("/api/sweep", [&](const httplib::Request& request, httplib::Response& response) {
    guarded(response, [&] {
      const std::string sweep_id = sweep_parameter(request);
      v1::GetSweepRequest get;
      get.set_sweep_id(sweep_id);
      v1::SweepStatus status;
      check_rpc(connection.stub().GetSweep(connection.unary_context().get(), get, &status),
                "status " + sweep_id);
      v1::ResultsRequest results_request;
      results_request.set_sweep_id(status.sweep_id());
      v1::ResultsResponse results;
      check_rpc(
          connection.stub().Results(connection.unary_context().get(), results_request, &results),
          "results " + sweep_id);
      v1::ListJobsRequest jobs_request;
      jobs_request.set_sweep_id(status.sweep_id());
      v1::ListJobsResponse jobs;
      check_rpc(connection.stub().ListJobs(connection.unary_context().get(), jobs_request, &jobs),
                "jobs " + sweep_id);
      nlohmann::json errors = nlohmann::json::array();
      for (const std::string& error : status.errors()) errors.push_back(error);
      const nlohmann::json body{{"status", table_value(status_table({&status}, false))[0]},
                                {"results", table_value(results_table(results, false))},
                                {"complete", results.complete()},
                                {"jobs", table_value(jobs_table(jobs, false))},
                                {"errors", errors}};
      response.set_content(body.dump(), "application/json");
    });
  });
  http.Get("/api/results", [&](const httplib::Request& request, httplib::Response& response) {
    guarded(response, [&] {
      v1::ResultsRequest results_request;
      results_request.set_sweep_id(sweep_parameter(request));
      v1::ResultsResponse results;
      check_rpc(
          connection.stub().Results(connection.unary_context().get(), results_request, &results),
          "results " + results_request.sweep_id());
      reply_table(request, response, results_table(results, false), "results");
    });
  });
  http.Get("/api/jobs", [&](const httplib::Request& request, httplib::Response& response) {
    guarded(response, [&] {
      v1::ListJobsRequest jobs_request;
      jobs_request.set_sweep_id(sweep_parameter(request));
      v1::ListJobsResponse jobs;
      check_rpc(connection.stub().ListJobs(connection.unary_context().get(), jobs_request, &jobs),
                "jobs " + jobs_request.sweep_id());
      reply_table(request, response, jobs_table(jobs, false), "jobs");
    });
  });
  http.Get("/api/cycles", [&](const httplib::Request& request, httplib::Response& response) {
    guarded(response, [&] {
      const auto cycles_request = job_request<v1::CyclesRequest>(request);
      v1::CyclesResponse cycles;
      check_rpc(connection.stub().Cycles(connection.unary_context().get(), cycles_request, &cycles),
                "cycles " + cycles_request.sweep_id());
      reply_table(request, response, cycles_table(cycles, false), "cycles");
    });
  });
  http.Get("/api/trajectories", [&](const httplib::Request& request, httplib::Response& response) {
    guarded(response, [&] {
      const auto trajectories_request = job_request<v1::TrajectoriesRequest>(request);
      v1::TrajectoriesResponse trajectories;
      check_rpc(connection.stub().Trajectories(connection.unary_context().get(),
                                               trajectories_request, &trajectories),
                "trajectories " + trajectories_request.sweep_id());
      reply_table(request, response, trajectories_table(trajectories, false), "trajectories");
    });
  });

  const int port = listen.port == 0
                       ? http.bind_to_any_port(listen.host.c_str())
                       : (http.bind_to_port(listen.host.c_str(), listen.port) ? listen.port : -1);
  if (port <= 0) {
    throw CommandError(kExitUsage, "--listen " + flags.listen +
                                       ": cannot listen there (address in use, or not "
                                       "an address of this machine?)");
  }
  const std::string shown_host =
      listen.host.find(':') != std::string::npos ? "[" + listen.host + "]" : listen.host;
  std::fprintf(stderr, "granrheo dashboard: http://%s:%d/ (Ctrl-C ends it)\n", shown_host.c_str(),
               port);
  std::fflush(stderr);
  common::StopWatcher watcher(signals, [&http](int) { http.stop(); });
  http.listen_after_bind();
}

}  // namespace

void add_dashboard_command(CLI::App& app) {
  auto flags = std::make_shared<DashboardFlags>();
  CLI::App* command = app.add_subcommand(
      "dashboard",
      "serve a live web page of the server's sweeps on this machine: progress, jobs, workers, "
      "G', G'', A against gamma0, per-cycle series, trajectories, CSV downloads");
  command
      ->add_option("--listen", flags->listen,
                   "host:port to serve the page on (port 0: any free port; printed on stderr)")
      ->check(CLI::Validator(listen_problem, "HOST:PORT"))
      ->capture_default_str();
  command->add_flag("--allow-remote", flags->allow_remote,
                    "allow a --listen address beyond loopback (anyone who reaches it reads "
                    "the server's sweeps with your token)");
  flags->connection.add_to(command);
  command->callback([flags] { serve(*flags); });
}

}  // namespace granrheo::client
