// Client channels to the coordinator, plaintext or TLS, for the worker and
// the client alike.
#ifndef CLPSWEEP_COMMON_CHANNEL_H_
#define CLPSWEEP_COMMON_CHANNEL_H_

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

namespace clpsweep {

struct ChannelOptions {
  std::string tls_ca_pem;       // set: TLS, verifying the server with this CA
  std::string tls_server_name;  // override of the name checked in the certificate
  int max_receive_bytes = 256 << 20;
  int max_send_bytes = 256 << 20;
  double max_reconnect_backoff_s = 0;  // 0: gRPC's default (120 s)
};

std::shared_ptr<grpc::Channel> MakeChannel(const std::string& address,
                                           const ChannelOptions& options);

}  // namespace clpsweep

#endif  // CLPSWEEP_COMMON_CHANNEL_H_
