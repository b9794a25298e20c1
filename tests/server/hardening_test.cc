// Hostile or broken input to the server's parts, each of which once crashed a program, reached
// a log line or a terminal raw, or let the server run on a file it cannot trust: token files
// and variables, ids and names, bytes that are not the request message, a damaged, shared or
// read-only database, and more Watch streams or calls than the server has threads for.
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>

#include "client/table.h"
#include "common/text.h"
#include "common/token_file.h"
#include "server/auth.h"
#include "server/job_queue.h"
#include "server/log.h"
#include "server/server.h"
#include "tests/server/grpc_support.h"
#include "tests/server/test_support.h"

namespace granrheo::server {
namespace {

using testing::context_with;
using testing::kClientToken;
using testing::kWorkerToken;

constexpr const char* kSecret = "SECRET-part-of-the-token";

void write_file(const std::string& path, const std::string& content, mode_t mode = 0600) {
  std::ofstream(path, std::ios::binary) << content;
  chmod(path.c_str(), mode);
}

// ---------------------------------------------------------------------------------------
// Token files and variables

TEST(TokenFile, ANewlineControlByteOrNulInsideIsRefusedNamingTheFileNeverTheToken) {
  testing::ScratchDir dir;
  const std::pair<const char*, std::string> cases[] = {
      {"newline", std::string("abc\n") + kSecret},
      {"carriage return", std::string("abc\r") + kSecret},
      {"escape", std::string("abc\x1b[31m") + kSecret},
      {"NUL", std::string("abc") + std::string(1, '\0') + kSecret},
      {"tab", std::string("abc\t") + kSecret},
      {"space", std::string("abc ") + kSecret},
      {"DEL", std::string("abc\x7f") + kSecret},
      {"non-ASCII", std::string("abc\xc3\xa9") + kSecret},
  };
  for (const auto& [what, token] : cases) {
    const std::string path = dir.file("token");
    write_file(path, token + "\n");
    try {
      common::load_token_file(path);
      ADD_FAILURE() << "a token with a " << what << " inside was accepted";
    } catch (const common::TokenError& error) {
      const std::string message = error.what();
      EXPECT_NE(message.find(path), std::string::npos) << what << ": " << message;
      EXPECT_EQ(message.find(kSecret), std::string::npos)
          << what << ": the message shows the token";
      EXPECT_EQ(message.find("abc"), std::string::npos) << what << ": the message shows the token";
    }
  }
}

TEST(TokenFile, SurroundingWhitespaceAndTheTrailingNewlineAreTrimmed) {
  testing::ScratchDir dir;
  write_file(dir.file("t"), std::string("  ") + kSecret + "\r\n");
  const common::LoadedToken loaded = common::load_token_file(dir.file("t"));
  EXPECT_EQ(loaded.token, kSecret);
  EXPECT_TRUE(loaded.warnings.empty());
  write_file(dir.file("empty"), "\n");
  EXPECT_THROW(common::load_token_file(dir.file("empty")), common::TokenError);
  EXPECT_THROW(common::load_token_file(dir.file("missing")), common::TokenError);
  write_file(dir.file("huge"), std::string(common::kMaxTokenFileBytes + 1, 'x'));
  EXPECT_THROW(common::load_token_file(dir.file("huge")), common::TokenError);
}

TEST(TokenFile, AFileOthersMayReadOrAShortTokenIsWarnedAbout) {
  testing::ScratchDir dir;
  write_file(dir.file("open"), std::string(kSecret) + "\n", 0644);
  const common::LoadedToken open = common::load_token_file(dir.file("open"));
  EXPECT_EQ(open.token, kSecret);
  ASSERT_EQ(open.warnings.size(), 1u);
  EXPECT_NE(open.warnings[0].find("0644"), std::string::npos) << open.warnings[0];
  EXPECT_NE(open.warnings[0].find("chmod 600 " + dir.file("open")), std::string::npos);

  write_file(dir.file("short"), "0123456789\n");
  const common::LoadedToken short_one = common::load_token_file(dir.file("short"));
  ASSERT_EQ(short_one.warnings.size(), 1u);
  EXPECT_NE(short_one.warnings[0].find("shorter than 16 bytes"), std::string::npos);
  EXPECT_EQ(short_one.warnings[0].find("0123456789"), std::string::npos);
}

TEST(TokenFile, ATokenInTheEnvironmentGetsTheSameCheck) {
  EXPECT_EQ(common::token_from_environment("GRANRHEO_TOKEN", std::string(kSecret) + "\n").token,
            kSecret);
  EXPECT_TRUE(common::token_from_environment("GRANRHEO_TOKEN", "").token.empty());
  try {
    common::token_from_environment("GRANRHEO_TOKEN", std::string("abc\n") + kSecret);
    ADD_FAILURE() << "a newline inside GRANRHEO_TOKEN was accepted";
  } catch (const common::TokenError& error) {
    EXPECT_NE(std::string(error.what()).find("GRANRHEO_TOKEN"), std::string::npos);
    EXPECT_EQ(std::string(error.what()).find(kSecret), std::string::npos);
  }
}

TEST(TokenFile, TheServerRefusesATokenMetadataCannotCarry) {
  EXPECT_THROW(Authenticator(std::string("abc\n") + kSecret, kWorkerToken), std::invalid_argument);
  EXPECT_THROW(Authenticator(kClientToken, std::string("abc\x01") + kSecret),
               std::invalid_argument);
  testing::ScratchDir dir;
  ServerOptions options = testing::loopback_options(dir);
  options.client_token = std::string("abc\n") + kSecret;
  try {
    Server(options).start();
    ADD_FAILURE() << "the server started with a newline in its client token";
  } catch (const std::runtime_error& error) {
    EXPECT_NE(std::string(error.what()).find("client token"), std::string::npos) << error.what();
    EXPECT_EQ(std::string(error.what()).find(kSecret), std::string::npos);
  }
}

// ---------------------------------------------------------------------------------------
// Ids and names

TEST(Text, IdsAreOnlyTheSafeCharacters) {
  EXPECT_EQ(common::id_problem("node-7.cluster:4242@rack_2"), "");
  EXPECT_EQ(common::id_problem(""), "is required");
  EXPECT_EQ(common::id_problem(std::string(129, 'a')), "at most 128 characters, got 129");
  for (const std::string& bad : std::vector<std::string>{"w\n1", "w\x1b[2J", std::string("w\0", 2),
                                                         "w 1", "w/1", "w\xc3\xa9"}) {
    EXPECT_EQ(common::id_problem(bad), "character 2 is not one of A-Z a-z 0-9 . _ : @ -")
        << common::escape_text(bad);
  }
}

TEST(Text, NamesCountCharactersAndRefuseControlCharacters) {
  std::string emoji;
  for (int i = 0; i < 200; ++i) emoji += "\xf0\x9f\x98\x80";  // U+1F600, 4 bytes
  EXPECT_EQ(common::utf8_length(emoji), 200u);
  EXPECT_EQ(common::text_problem(emoji, 200), "");
  EXPECT_EQ(common::text_problem(emoji + "\xf0\x9f\x98\x80", 200),
            "at most 200 characters, got 201");
  EXPECT_EQ(common::text_problem("ab\x1b[2J", 200), "character 3 is a control character (U+001B)");
  EXPECT_EQ(common::text_problem("\xc2\x9b"
                                 "31m",
                                 200),
            "character 1 is a control character (U+009B)");
  EXPECT_EQ(common::text_problem("a\x7f", 200), "character 2 is a control character (U+007F)");
  EXPECT_EQ(common::text_problem("a\xff", 200), "is not UTF-8 (byte 2)");
  EXPECT_EQ(common::text_problem("a\xc0\x80", 200), "is not UTF-8 (byte 2)") << "overlong NUL";
}

TEST(Text, EscapingLeavesNoControlCharacterAndKeepsTheRest) {
  EXPECT_EQ(common::escape_text("line\n[fake] forged\x1b[31m\\"),
            "line\\n[fake] forged\\x1b[31m\\\\");
  EXPECT_EQ(common::escape_text(std::string("a\0b", 3)), "a\\x00b");
  EXPECT_EQ(common::escape_text("\xc2\x9b"
                                "2J\xff"),
            "\\u009b2J\\xff");
  EXPECT_EQ(common::escape_text("G' \xce\xbc=0.1 \xf0\x9f\x98\x80"),
            "G' \xce\xbc=0.1 \xf0\x9f\x98\x80");
}

class HardenedServer : public ::testing::Test {
 protected:
  void start(ServerOptions options) {
    server_ = std::make_unique<Server>(std::move(options));
    server_->start();
    channel_ = testing::loopback_channel(server_->port());
    client_ = std::make_unique<testing::TestClient>(channel_);
  }
  void SetUp() override { start(testing::loopback_options(dir_)); }
  void restart_with_threads(int max_threads, int max_watch_streams) {
    server_.reset();
    ServerOptions options = testing::loopback_options(dir_);
    options.max_threads = max_threads;
    options.max_watch_streams = max_watch_streams;
    start(options);
  }

  grpc::Status submit(const v1::SweepSpec& spec) {
    v1::SubmitRequest request;
    *request.mutable_spec() = spec;
    v1::SubmitResponse response;
    return client_->sweeps->Submit(context_with(kClientToken).get(), request, &response);
  }

  testing::ScratchDir dir_;
  std::unique_ptr<Server> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<testing::TestClient> client_;
};

TEST_F(HardenedServer, AWorkerIdOutsideTheSafeCharactersIsRefusedAndLeasesNothing) {
  ASSERT_TRUE(submit(testing::small_sweep({0.1}, {0.01}, 1)).ok());
  for (const std::string& bad :
       std::vector<std::string>{"w\n[fake] forged", "w\x1b[2J", std::string("w\0x", 3), "w 1"}) {
    v1::LeaseRequest request;
    request.set_worker_id(bad);
    request.set_job_params_revision(contract::kJobParamsRevision);
    v1::LeaseResponse response;
    const grpc::Status status =
        client_->workers->Lease(context_with(kWorkerToken).get(), request, &response);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << common::escape_text(bad);
    EXPECT_EQ(status.error_message(), "worker_id: character 2 is not one of A-Z a-z 0-9 . _ : @ -");
  }
  EXPECT_TRUE(client_->lease("w1").has_job()) << "the refused leases took the job";
}

// A worker that reads another revision of the job parameters (an older build, which would drop
// a field it does not know and run its default) is refused, and the job stays queued.
TEST_F(HardenedServer, AWorkerOfAnotherJobParamsRevisionIsRefusedAndLeasesNothing) {
  ASSERT_TRUE(submit(testing::small_sweep({0.1}, {0.01}, 1)).ok());
  for (int revision : {0, contract::kJobParamsRevision - 1, contract::kJobParamsRevision + 1}) {
    v1::LeaseRequest request;
    request.set_worker_id("old");
    request.set_job_params_revision(revision);
    v1::LeaseResponse response;
    const grpc::Status status =
        client_->workers->Lease(context_with(kWorkerToken).get(), request, &response);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << revision;
    EXPECT_NE(status.error_message().find("install the same granrheo build"), std::string::npos)
        << status.error_message();
    EXPECT_FALSE(response.has_job());
  }
  EXPECT_TRUE(client_->lease("w1").has_job()) << "the refused leases took the job";
}

TEST_F(HardenedServer, ASweepNameWithAControlCharacterIsRefusedNamingTheField) {
  for (const std::string& bad :
       std::vector<std::string>{"a\nb", "a\x1b[2J", std::string("a\0", 2), "a\x7f", "a\xc2\x9b"}) {
    v1::SweepSpec spec = testing::small_sweep({0.1}, {0.01}, 1);
    spec.set_name(bad);
    const grpc::Status status = submit(spec);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << common::escape_text(bad);
    EXPECT_EQ(status.error_message().rfind("spec.name: character 2 is a control character", 0), 0u)
        << status.error_message();
  }
}

TEST_F(HardenedServer, ANameOf200EmojiIsAccepted) {
  std::string emoji;
  for (int i = 0; i < 200; ++i) emoji += "\xf0\x9f\x98\x80";
  v1::SweepSpec spec = testing::small_sweep({0.1}, {0.01}, 1);
  spec.set_name(emoji);
  const grpc::Status status = submit(spec);
  EXPECT_TRUE(status.ok()) << status.error_message();
  spec.set_name(emoji + "\xf0\x9f\x98\x80");
  EXPECT_EQ(submit(spec).error_message(), "spec.name: at most 200 characters, got 201");
}

TEST(ServerLog, AMessageWithControlCharactersStaysOneEscapedLine) {
  ::testing::internal::CaptureStderr();
  server_log().warn("name {}",
                    "x\n[2026-01-01 00:00:00.000] [granrheo-server] [info] forged\x1b[31m");
  const std::string written = ::testing::internal::GetCapturedStderr();
  EXPECT_EQ(std::count(written.begin(), written.end(), '\n'), 1) << written;
  EXPECT_EQ(written.find("\x1b[31m"), std::string::npos) << written;
  EXPECT_NE(written.find("x\\n[2026-01-01"), std::string::npos) << written;
}

TEST(CliTable, TextAndCsvCellsAreEscapedAndJsonIsAscii) {
  client::Table table({"sweep_id", "name"});
  table.add_row({"abc", "old\x1b[2J\nname \xc2\x9b"});
  std::ostringstream text, csv, json;
  table.write_text(text);
  table.write_csv(csv);
  table.write_json(json);
  const std::string as_text = text.str(), as_csv = csv.str(), as_json = json.str();
  for (const std::string& out : {as_text, as_csv, as_json}) {
    EXPECT_EQ(out.find('\x1b'), std::string::npos) << out;
    EXPECT_EQ(out.find("\xc2\x9b"), std::string::npos) << out;
  }
  EXPECT_EQ(std::count(as_text.begin(), as_text.end(), '\n'), 3) << as_text;
  EXPECT_NE(as_text.find("old\\x1b[2J\\nname \\u009b"), std::string::npos) << as_text;
  EXPECT_EQ(std::count(as_csv.begin(), as_csv.end(), '\n'), 2) << as_csv;
}

// ---------------------------------------------------------------------------------------
// Bytes that are not the request message

// Runs one call of `method` carrying `bytes` as its (only) message over a generic stub.
grpc::Status raw_call(const std::shared_ptr<grpc::Channel>& channel, const std::string& method,
                      const std::string& bytes, const std::string& token) {
  grpc::GenericStub stub(channel);
  grpc::CompletionQueue queue;
  auto context = context_with(token);
  auto call = stub.PrepareCall(context.get(), method, &queue);
  auto step = [&queue] {
    void* tag = nullptr;
    bool ok = false;
    return queue.Next(&tag, &ok) && ok;
  };
  call->StartCall(nullptr);
  step();
  grpc::Slice slice(bytes);
  grpc::ByteBuffer message(&slice, 1);
  call->Write(message, nullptr);
  step();
  call->WritesDone(nullptr);
  step();
  grpc::Status status;
  call->Finish(&status, nullptr);
  step();
  return status;
}

TEST_F(HardenedServer, BytesThatAreNotTheRequestAreInvalidArgument) {
  // A field-1 length prefix of 127 bytes with 3 bytes behind it: truncated, no message.
  const std::string garbage = "\x0a\x7f\xff\xff\xff";
  for (const auto& [method, token] : {std::pair{"/granrheo.v1.SweepService/GetSweep", kClientToken},
                                      {"/granrheo.v1.SweepService/Submit", kClientToken},
                                      {"/granrheo.v1.SweepService/Watch", kClientToken},
                                      {"/granrheo.v1.WorkerService/Lease", kWorkerToken}}) {
    const grpc::Status status = raw_call(channel_, method, garbage, token);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
        << method << ": " << status.error_message();
  }
  const grpc::Status status =
      raw_call(channel_, "/granrheo.v1.SweepService/GetSweep", garbage, kClientToken);
  EXPECT_NE(status.error_message().find("/granrheo.v1.SweepService/GetSweep"), std::string::npos)
      << status.error_message();
  v1::ListSweepsResponse sweeps;
  EXPECT_TRUE(client_->sweeps->ListSweeps(context_with(kClientToken).get(), {}, &sweeps).ok())
      << "the server stopped serving";
}

TEST_F(HardenedServer, BytesThatAreNotAReportEndTheStreamWithInvalidArgument) {
  const grpc::Status status =
      raw_call(channel_, "/granrheo.v1.WorkerService/Report", "\x0a\x7f\xff", kWorkerToken);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
  EXPECT_NE(status.error_message().find("granrheo.v1.JobReport"), std::string::npos)
      << status.error_message();
  // A stream that ends without a message still ends OK.
  auto context = context_with(kWorkerToken);
  auto stream = client_->workers->Report(context.get());
  stream->WritesDone();
  const grpc::Status ended = stream->Finish();
  EXPECT_TRUE(ended.ok()) << ended.error_message();
}

// ---------------------------------------------------------------------------------------
// The database file

// A database with one sweep of many jobs, closed (so its WAL is folded into the file).
void make_database(const std::string& path) {
  JobQueue queue(path, QueueOptions{});
  queue.submit(testing::small_sweep({0.0, 0.1, 0.2, 0.3, 0.5, 1.0}, {1e-4, 1e-3, 1e-2}, 50));
}

TEST(Database, BytesOverwrittenInTheMiddleOfTheFileStopTheServerSayingHowToRecover) {
  testing::ScratchDir dir;
  const std::string path = dir.file("granrheo.db");
  make_database(path);
  std::fstream file(path, std::ios::in | std::ios::out | std::ios::binary);
  file.seekg(0, std::ios::end);
  const std::streamoff size = file.tellg();
  ASSERT_GT(size, 16 * 4096) << "the database is too small to damage its middle";
  // Pages are 4096 bytes: overwrite two whole pages half way into the file.
  std::mt19937 random(14);
  std::string noise(2 * 4096, '\0');
  for (char& byte : noise) byte = static_cast<char>(random());
  file.seekp((size / 2) / 4096 * 4096);
  file.write(noise.data(), static_cast<std::streamsize>(noise.size()));
  file.close();
  try {
    JobQueue queue(path, QueueOptions{});
    ADD_FAILURE() << "the server opened a damaged database";
  } catch (const std::runtime_error& error) {
    const std::string message = error.what();
    EXPECT_NE(message.find("database " + path + " is damaged"), std::string::npos) << message;
    EXPECT_NE(message.find("quick_check"), std::string::npos) << message;
    EXPECT_NE(message.find(".recover"), std::string::npos) << message;
  }
}

TEST(Database, ASecondServerOnTheSameFileIsRefusedNamingTheHolder) {
  testing::ScratchDir dir;
  const std::string path = dir.file("granrheo.db");
  JobQueue first(path, QueueOptions{});
  try {
    JobQueue second(path, QueueOptions{});
    ADD_FAILURE() << "a second server opened a database in use";
  } catch (const std::runtime_error& error) {
    const std::string message = error.what();
    EXPECT_NE(message.find("is in use by another granrheo server (pid " + std::to_string(getpid()) +
                           " on "),
              std::string::npos)
        << message;
    EXPECT_NE(message.find(path + ".lock"), std::string::npos) << message;
  }
}

TEST(Database, TheFileIsFreeAgainOnceItsServerHasGone) {
  testing::ScratchDir dir;
  const std::string path = dir.file("granrheo.db");
  { JobQueue first(path, QueueOptions{}); }
  EXPECT_NO_THROW(JobQueue(path, QueueOptions{}));
}

// ---------------------------------------------------------------------------------------
// Threads: Watch streams and the sync server's pool

// A Watch of `sweep` kept open on its own context; its first status has arrived once
// started() holds (or it was refused: then status() says why).
class OpenWatch {
 public:
  OpenWatch(v1::SweepService::Stub& stub, const std::string& sweep) {
    thread_ = std::thread([this, &stub, sweep] {
      context_.AddMetadata("authorization", std::string("Bearer ") + kClientToken);
      v1::WatchRequest request;
      request.set_sweep_id(sweep);
      auto reader = stub.Watch(&context_, request);
      v1::SweepStatus update;
      while (reader->Read(&update)) started_ = true;
      status_ = reader->Finish();
      ended_ = true;
    });
  }
  ~OpenWatch() { close(); }
  bool settled() const { return started_ || ended_; }
  bool started() const { return started_; }
  bool ended() const { return ended_; }
  const grpc::Status& status() const { return status_; }  // REQUIRES: ended()
  void close() {
    context_.TryCancel();
    if (thread_.joinable()) thread_.join();
  }

 private:
  grpc::ClientContext context_;
  std::thread thread_;
  std::atomic<bool> started_{false}, ended_{false};
  grpc::Status status_;
};

bool settle(const std::vector<std::unique_ptr<OpenWatch>>& watches) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (std::chrono::steady_clock::now() < deadline) {
    bool all = true;
    for (const auto& watch : watches) all = all && watch->settled();
    if (all) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return false;
}

TEST_F(HardenedServer, WatchStreamsBeyondTheBoundAreRefusedWithResourceExhausted) {
  restart_with_threads(16, 3);
  const std::string sweep = client_->submit(testing::small_sweep({0.1}, {0.01}, 1));
  std::vector<std::unique_ptr<OpenWatch>> watches;
  for (int i = 0; i < 3; ++i) {
    watches.push_back(std::make_unique<OpenWatch>(*client_->sweeps, sweep));
  }
  ASSERT_TRUE(settle(watches));
  for (const auto& watch : watches) EXPECT_TRUE(watch->started());
  watches.push_back(std::make_unique<OpenWatch>(*client_->sweeps, sweep));
  ASSERT_TRUE(settle(watches));
  ASSERT_TRUE(watches.back()->ended()) << "a fourth Watch stream was served";
  EXPECT_EQ(watches.back()->status().error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(watches.back()->status().error_message().find("at most 3"), std::string::npos)
      << watches.back()->status().error_message();
  // Unary calls still have threads, and a closed stream frees its place.
  EXPECT_EQ(client_->status(sweep).jobs_total(), 1);
  // The server notices a client that left at its next update, within a second.
  watches.front()->close();
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  bool started = false;
  while (!started && std::chrono::steady_clock::now() < deadline) {
    OpenWatch watch(*client_->sweeps, sweep);
    while (!watch.settled() && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    started = watch.started();
    if (!started) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_TRUE(started) << "the freed place was never given to a new Watch";
}

TEST_F(HardenedServer, StreamsBeyondTheThreadBoundAreRefusedInsteadOfGrowingThePool) {
  restart_with_threads(16, 8);
  // A Report stream that sends nothing holds a server thread in Read() until it is closed.
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::unique_ptr<grpc::ClientReaderWriter<v1::JobReport, v1::ReportAck>>> streams;
  for (int i = 0; i < 32; ++i) {
    contexts.push_back(context_with(kWorkerToken));
    streams.push_back(client_->workers->Report(contexts.back().get()));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  int refused = 0;
  for (auto& stream : streams) {
    stream->WritesDone();
    const grpc::Status status = stream->Finish();
    if (status.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED) ++refused;
  }
  EXPECT_GT(refused, 0) << "32 streams at once got 32 threads from a pool of 16";
}

}  // namespace
}  // namespace granrheo::server
