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
  // HTTP/2 pings this often, even between calls, so that a connection whose
  // link was cut is found dead within keepalive_s + keepalive_timeout_s and
  // redialled, instead of waiting on TCP's retransmission backoff. The
  // coordinator accepts pings this frequent (kMinPingIntervalS).
  double keepalive_s = 10;
  double keepalive_timeout_s = 5;
};

// The shortest ping interval the coordinator tolerates from a client.
inline constexpr double kMinPingIntervalS = 5;

std::shared_ptr<grpc::Channel> MakeChannel(const std::string& address,
                                           const ChannelOptions& options);

}  // namespace clpsweep

#endif  // CLPSWEEP_COMMON_CHANNEL_H_
