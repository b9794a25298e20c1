#include "common/grpc/connection.h"

#include <fstream>
#include <sstream>

#include "common/message_limits.h"

namespace granrheo::common {

namespace {

std::shared_ptr<grpc::ChannelCredentials> credentials(const std::string& tls_ca_file) {
  if (tls_ca_file.empty()) return grpc::InsecureChannelCredentials();
  std::ifstream file(tls_ca_file, std::ios::binary);
  if (!file) throw ChannelError("cannot read TLS CA file " + tls_ca_file);
  std::ostringstream pem;
  pem << file.rdbuf();
  grpc::SslCredentialsOptions ssl;
  ssl.pem_root_certs = pem.str();
  return grpc::SslCredentials(ssl);
}

}  // namespace

std::shared_ptr<grpc::Channel> make_channel(const std::string& address,
                                            const std::string& tls_ca_file,
                                            grpc::ChannelArguments arguments) {
  const std::shared_ptr<grpc::ChannelCredentials> channel_credentials = credentials(tls_ca_file);
  arguments.SetMaxReceiveMessageSize(kMaxMessageBytes);
  arguments.SetMaxSendMessageSize(kMaxMessageBytes);
  arguments.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, 10000);
  arguments.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 5000);
  return grpc::CreateCustomChannel(address, channel_credentials, arguments);
}

void add_bearer_token(grpc::ClientContext* context, const std::string& token) {
  context->AddMetadata(kAuthorizationMetadata, "Bearer " + token);
}

}  // namespace granrheo::common
