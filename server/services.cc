#include "server/services.h"

#include <cmath>
#include <thread>

#include "common/grpc/request_parsing.h"
#include "granrheo/contract/job_params.h"
#include "server/log.h"
#include "server/validation.h"

namespace granrheo::server {

namespace {

// Runs a queue call, mapping its failures to status codes. Unexpected errors are logged
// (they carry no token: tokens never reach the queue) and reported as INTERNAL.
template <typename Call>
grpc::Status guarded(const char* method, Call&& call) {
  try {
    call();
    return grpc::Status::OK;
  } catch (const QueueError& error) {
    switch (error.code()) {
      case QueueError::Code::kNotFound:
        return {grpc::StatusCode::NOT_FOUND, error.what()};
      case QueueError::Code::kFailedPrecondition:
        return {grpc::StatusCode::FAILED_PRECONDITION, error.what()};
      case QueueError::Code::kInvalidArgument:
        return {grpc::StatusCode::INVALID_ARGUMENT, error.what()};
      case QueueError::Code::kResourceExhausted:
        return {grpc::StatusCode::RESOURCE_EXHAUSTED, error.what()};
    }
    return {grpc::StatusCode::INTERNAL, error.what()};
  } catch (const sqlite::SqliteError& error) {
    server_log().error("{}: storage error: {}", method, error.what());
    const bool busy =
        (error.code() & 0xff) == SQLITE_BUSY || (error.code() & 0xff) == SQLITE_LOCKED;
    return {busy ? grpc::StatusCode::UNAVAILABLE : grpc::StatusCode::INTERNAL,
            std::string("storage error: ") + error.what()};
  } catch (const std::exception& error) {
    server_log().error("{}: {}", method, error.what());
    return {grpc::StatusCode::INTERNAL, error.what()};
  }
}

grpc::Status invalid(const std::vector<FieldError>& errors) {
  return {grpc::StatusCode::INVALID_ARGUMENT, describe(errors)};
}

// Unknown fields and the sweep reference (id, id prefix or name) of a read request.
std::vector<FieldError> check_sweep_request(const google::protobuf::Message& request,
                                            const std::string& sweep_id) {
  std::vector<FieldError> errors;
  contract::find_unknown_fields(request, "", "request", &errors);
  check_sweep_reference("sweep_id", sweep_id, &errors);
  return errors;
}

std::vector<FieldError> check_job_request(const google::protobuf::Message& request,
                                          const std::string& sweep_id, double mu, double gamma0,
                                          int sample) {
  std::vector<FieldError> errors = check_sweep_request(request, sweep_id);
  if (!std::isfinite(mu) || mu < 0) errors.push_back({"mu", "must be finite and >= 0"});
  if (!std::isfinite(gamma0) || gamma0 <= 0) errors.push_back({"gamma0", "must be finite and > 0"});
  if (sample < 0) errors.push_back({"sample", "must be >= 0, got " + std::to_string(sample)});
  return errors;
}

}  // namespace

grpc::Status SweepServiceImpl::Submit(grpc::ServerContext* context,
                                      const v1::SubmitRequest* request,
                                      v1::SubmitResponse* response) {
  if (auto status = auth_.check(*context, Role::kClient); !status.ok()) return status;
  if (const auto errors = validate_submit(*request); !errors.empty()) return invalid(errors);
  return guarded("Submit", [&] {
    const SubmitOutcome outcome = queue_.submit(request->spec());
    response->set_sweep_id(outcome.sweep_id);
    response->set_jobs(outcome.jobs);
    response->set_jobs_shared(outcome.jobs_shared);
    server_log().info("sweep {} '{}' submitted: {} jobs, {} shared", outcome.sweep_id,
                      request->spec().name(), outcome.jobs, outcome.jobs_shared);
  });
}

grpc::Status SweepServiceImpl::GetSweep(grpc::ServerContext* context,
                                        const v1::GetSweepRequest* request,
                                        v1::SweepStatus* response) {
  if (auto status = auth_.check(*context, Role::kClient); !status.ok()) return status;
  if (auto errors = check_sweep_request(*request, request->sweep_id()); !errors.empty()) {
    return invalid(errors);
  }
  return guarded("GetSweep", [&] { *response = queue_.status_with_workers(request->sweep_id()); });
}

grpc::Status SweepServiceImpl::ListSweeps(grpc::ServerContext* context,
                                          const v1::ListSweepsRequest* request,
                                          v1::ListSweepsResponse* response) {
  if (auto status = auth_.check(*context, Role::kClient); !status.ok()) return status;
  std::vector<FieldError> errors;
  contract::find_unknown_fields(*request, "", "request", &errors);
  if (!errors.empty()) return invalid(errors);
  return guarded("ListSweeps", [&] {
    for (v1::SweepStatus& sweep : queue_.list()) *response->add_sweeps() = std::move(sweep);
    for (v1::WorkerInfo& worker : queue_.workers()) *response->add_workers() = std::move(worker);
  });
}

grpc::Status SweepServiceImpl::Watch(grpc::ServerContext* context, const v1::WatchRequest* request,
                                     grpc::ServerWriter<v1::SweepStatus>* writer) {
  if (auto status = auth_.check(*context, Role::kClient); !status.ok()) return status;
  if (auto errors = check_sweep_request(*request, request->sweep_id()); !errors.empty()) {
    return invalid(errors);
  }
  // Counted up first, so that racing streams can never pass the bound together.
  if (watch_streams_.fetch_add(1) >= max_watch_streams_) {
    watch_streams_.fetch_sub(1);
    return {grpc::StatusCode::RESOURCE_EXHAUSTED,
            "too many Watch streams open (at most " + std::to_string(max_watch_streams_) +
                ", the server's --max-watch-streams): retry later or poll GetSweep"};
  }
  struct Release {
    std::atomic<int>& count;
    ~Release() { count.fetch_sub(1); }
  } release{watch_streams_};
  constexpr auto kMinInterval = std::chrono::milliseconds(200);
  constexpr auto kMaxInterval = std::chrono::seconds(1);
  // A name or prefix is resolved once: the stream follows that sweep even if a later one
  // takes the same name.
  std::string sweep_id = request->sweep_id();
  while (true) {
    // The version is read before the status, so a change made while it is computed still
    // wakes the next wait.
    const uint64_t seen = queue_.version();
    v1::SweepStatus sweep;
    const grpc::Status status = guarded("Watch", [&] { sweep = queue_.status(sweep_id); });
    if (!status.ok()) return status;
    sweep_id = sweep.sweep_id();
    if (!writer->Write(sweep) || sweep.finished()) return grpc::Status::OK;
    const auto sent = std::chrono::steady_clock::now();
    queue_.wait_for_change(seen, kMaxInterval);
    if (queue_.closed()) return {grpc::StatusCode::UNAVAILABLE, "the server is shutting down"};
    if (context->IsCancelled()) return {grpc::StatusCode::CANCELLED, "the client left"};
    std::this_thread::sleep_until(sent + kMinInterval);
  }
}

grpc::Status SweepServiceImpl::Cancel(grpc::ServerContext* context,
                                      const v1::CancelRequest* request,
                                      v1::CancelResponse* response) {
  if (auto status = auth_.check(*context, Role::kClient); !status.ok()) return status;
  if (auto errors = check_sweep_request(*request, request->sweep_id()); !errors.empty()) {
    return invalid(errors);
  }
  return guarded("Cancel", [&] {
    response->set_jobs_cancelled(queue_.cancel(request->sweep_id()));
    server_log().info("sweep {} cancelled: {} jobs", request->sweep_id(),
                      response->jobs_cancelled());
  });
}

grpc::Status SweepServiceImpl::Results(grpc::ServerContext* context,
                                       const v1::ResultsRequest* request,
                                       v1::ResultsResponse* response) {
  if (auto status = auth_.check(*context, Role::kClient); !status.ok()) return status;
  if (auto errors = check_sweep_request(*request, request->sweep_id()); !errors.empty()) {
    return invalid(errors);
  }
  return guarded("Results", [&] { *response = queue_.results(request->sweep_id()); });
}

grpc::Status SweepServiceImpl::Cycles(grpc::ServerContext* context,
                                      const v1::CyclesRequest* request,
                                      v1::CyclesResponse* response) {
  if (auto status = auth_.check(*context, Role::kClient); !status.ok()) return status;
  if (auto errors = check_job_request(*request, request->sweep_id(), request->mu(),
                                      request->gamma0(), request->sample());
      !errors.empty()) {
    return invalid(errors);
  }
  return guarded("Cycles", [&] { *response = queue_.cycles(*request); });
}

grpc::Status SweepServiceImpl::Trajectories(grpc::ServerContext* context,
                                            const v1::TrajectoriesRequest* request,
                                            v1::TrajectoriesResponse* response) {
  if (auto status = auth_.check(*context, Role::kClient); !status.ok()) return status;
  if (auto errors = check_job_request(*request, request->sweep_id(), request->mu(),
                                      request->gamma0(), request->sample());
      !errors.empty()) {
    return invalid(errors);
  }
  return guarded("Trajectories", [&] { *response = queue_.trajectories(*request); });
}

grpc::Status SweepServiceImpl::ListJobs(grpc::ServerContext* context,
                                        const v1::ListJobsRequest* request,
                                        v1::ListJobsResponse* response) {
  if (auto status = auth_.check(*context, Role::kClient); !status.ok()) return status;
  if (auto errors = check_sweep_request(*request, request->sweep_id()); !errors.empty()) {
    return invalid(errors);
  }
  return guarded("ListJobs", [&] { *response = queue_.list_jobs(request->sweep_id()); });
}

grpc::Status WorkerServiceImpl::Lease(grpc::ServerContext* context, const v1::LeaseRequest* request,
                                      v1::LeaseResponse* response) {
  if (auto status = auth_.check(*context, Role::kWorker); !status.ok()) return status;
  std::vector<FieldError> errors;
  contract::find_unknown_fields(*request, "", "request", &errors);
  check_id("worker_id", request->worker_id(), &errors);
  if (request->slots() < 0 || request->slots() > kMaxWorkerSlots) {
    errors.push_back({"slots", "must be in [0, " + std::to_string(kMaxWorkerSlots) +
                                   "] (0 means 1), got " + std::to_string(request->slots())});
  }
  if (!errors.empty()) return invalid(errors);
  // A worker of another build reads jobs another way: an older one would drop a field it does
  // not know and run its default.
  if (request->job_params_revision() != contract::kJobParamsRevision) {
    return {grpc::StatusCode::FAILED_PRECONDITION,
            "the worker reads revision " + std::to_string(request->job_params_revision()) +
                " of the job parameters and this server writes revision " +
                std::to_string(contract::kJobParamsRevision) +
                ": install the same granrheo build on the worker as on the server"};
  }
  return guarded("Lease", [&] {
    *response = queue_.lease(request->worker_id(), std::max(1, request->slots()));
    if (response->has_job()) {
      server_log().info("job {} leased to {} (attempt {}, from cycle {})", response->job_id(),
                        request->worker_id(), response->attempt(), response->checkpoint_cycle());
    }
  });
}

grpc::Status WorkerServiceImpl::Report(
    grpc::ServerContext* context, grpc::ServerReaderWriter<v1::ReportAck, v1::JobReport>* stream) {
  if (auto status = auth_.check(*context, Role::kWorker); !status.ok()) return status;
  v1::JobReport report;
  uint64_t expected_sequence = 1;
  while (true) {
    common::take_unparsed_request();
    if (!stream->Read(&report)) {
      // Read() says only "no message": bad bytes or the end of the stream.
      if (const char* type = common::take_unparsed_request()) {
        return {grpc::StatusCode::INVALID_ARGUMENT,
                std::string("report: the bytes received are not a valid ") + type + " message"};
      }
      break;
    }
    std::vector<FieldError> errors = validate_report(report);
    // Reports on one stream count 1, 2, 3, ...: a gap or a repeat means a confused or forged
    // sender (a worker resends on a new stream, which counts from 1 again).
    if (report.sequence() != expected_sequence) {
      errors.push_back({"report.sequence", "must be " + std::to_string(expected_sequence) +
                                               " on this stream, got " +
                                               std::to_string(report.sequence())});
    }
    if (!errors.empty()) {
      server_log().warn("report refused: {}", describe(errors));
      return invalid(errors);
    }
    ++expected_sequence;
    v1::ReportAck ack;
    const grpc::Status status = guarded("Report", [&] { ack = queue_.report(report); });
    if (!status.ok()) {
      server_log().warn("report for job {} refused: {}", report.job_id(), status.error_message());
      return status;
    }
    if (report.has_finished() || report.has_failed() || report.has_release()) {
      server_log().info("job {} {}", report.job_id(),
                        report.has_finished() ? "done"
                        : report.has_failed() ? "failed"
                                              : "released");
    }
    if (!stream->Write(ack)) break;
  }
  return grpc::Status::OK;
}

}  // namespace granrheo::server
