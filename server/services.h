// The two gRPC services over one JobQueue. Each method is thin: authenticate, validate the
// request, call the queue, map its errors to status codes (the queue owns the logic).
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>

#include "granrheo.grpc.pb.h"
#include "server/auth.h"
#include "server/job_queue.h"

namespace granrheo::server {

// The client role's API: submit, read, watch, cancel.
class SweepServiceImpl final : public v1::SweepService::Service {
 public:
  // At most `max_watch_streams` Watch streams are open at once (each holds a thread of the
  // sync server); one more is refused with RESOURCE_EXHAUSTED.
  SweepServiceImpl(JobQueue& queue, const Authenticator& auth, int max_watch_streams)
      : queue_(queue), auth_(auth), max_watch_streams_(max_watch_streams) {}

  grpc::Status Submit(grpc::ServerContext* context, const v1::SubmitRequest* request,
                      v1::SubmitResponse* response) override;
  grpc::Status GetSweep(grpc::ServerContext* context, const v1::GetSweepRequest* request,
                        v1::SweepStatus* response) override;
  grpc::Status ListSweeps(grpc::ServerContext* context, const v1::ListSweepsRequest* request,
                          v1::ListSweepsResponse* response) override;
  // Streams the sweep's status at once, then whenever it changes (at most five times a
  // second) or every second, until the sweep is finished, the client leaves or the server
  // shuts down. RESOURCE_EXHAUSTED when max_watch_streams are open already.
  grpc::Status Watch(grpc::ServerContext* context, const v1::WatchRequest* request,
                     grpc::ServerWriter<v1::SweepStatus>* writer) override;
  grpc::Status Cancel(grpc::ServerContext* context, const v1::CancelRequest* request,
                      v1::CancelResponse* response) override;
  grpc::Status Results(grpc::ServerContext* context, const v1::ResultsRequest* request,
                       v1::ResultsResponse* response) override;
  grpc::Status Cycles(grpc::ServerContext* context, const v1::CyclesRequest* request,
                      v1::CyclesResponse* response) override;
  grpc::Status Trajectories(grpc::ServerContext* context, const v1::TrajectoriesRequest* request,
                            v1::TrajectoriesResponse* response) override;
  grpc::Status ListJobs(grpc::ServerContext* context, const v1::ListJobsRequest* request,
                        v1::ListJobsResponse* response) override;

 private:
  JobQueue& queue_;
  const Authenticator& auth_;
  const int max_watch_streams_;
  std::atomic<int> watch_streams_{0};
};

// The worker role's API: lease, then one report stream per job.
class WorkerServiceImpl final : public v1::WorkerService::Service {
 public:
  WorkerServiceImpl(JobQueue& queue, const Authenticator& auth) : queue_(queue), auth_(auth) {}

  grpc::Status Lease(grpc::ServerContext* context, const v1::LeaseRequest* request,
                     v1::LeaseResponse* response) override;
  // Acknowledges each report once committed; ends the stream with the refusal's code
  // (FAILED_PRECONDITION for a lease no longer held) at the first report refused, and with
  // INVALID_ARGUMENT at bytes that are not a JobReport.
  grpc::Status Report(grpc::ServerContext* context,
                      grpc::ServerReaderWriter<v1::ReportAck, v1::JobReport>* stream) override;

 private:
  JobQueue& queue_;
  const Authenticator& auth_;
};

}  // namespace granrheo::server
