// counting_proxy.h: a TCP forwarder on 127.0.0.1 that counts the bytes a
// client sends through it to a server, for tests that must tell how much of
// a request the server took before it refused the call (the kernel's
// per-process counters do not count socket recvmsg, which gRPC uses), and
// that can freeze, to play a peer that is gone without closing anything.
#ifndef BLENDSEG_TESTS_SERVER_COUNTING_PROXY_H_
#define BLENDSEG_TESTS_SERVER_COUNTING_PROXY_H_

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <mutex>
#include <thread>
#include <vector>

namespace blendseg::testing {

class CountingProxy {
 public:
  // Listens on 127.0.0.1:0 and forwards every connection to
  // 127.0.0.1:target_port. port() is 0 when it could not listen.
  explicit CountingProxy(int target_port) : target_port_(target_port) {
    listen_fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in address = Loopback(0);
    socklen_t length = sizeof(address);
    if (listen_fd_ < 0 ||
        ::bind(listen_fd_, reinterpret_cast<sockaddr*>(&address), sizeof(address)) != 0 ||
        ::listen(listen_fd_, 8) != 0 ||
        ::getsockname(listen_fd_, reinterpret_cast<sockaddr*>(&address), &length) != 0) {
      return;
    }
    port_ = ntohs(address.sin_port);
    acceptor_ = std::thread([this] { Accept(); });
  }

  ~CountingProxy() {
    ::shutdown(listen_fd_, SHUT_RDWR);
    {
      std::lock_guard<std::mutex> lock(mu_);
      stopping_ = true;
      for (int fd : fds_) ::shutdown(fd, SHUT_RDWR);
    }
    if (acceptor_.joinable()) acceptor_.join();
    for (std::thread& pump : pumps_) pump.join();
    for (int fd : fds_) ::close(fd);
    ::close(listen_fd_);
  }

  int port() const { return port_; }
  // Freeze stops forwarding in both directions, for good; the connections
  // stay open (what a host that lost power or network looks like).
  void Freeze() { frozen_.store(true); }
  // Bytes forwarded from clients to the server so far.
  uint64_t upstream_bytes() const { return upstream_.load(); }

 private:
  static sockaddr_in Loopback(int port) {
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_port = htons(static_cast<uint16_t>(port));
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    return address;
  }

  void Accept() {
    for (;;) {
      const int client = ::accept(listen_fd_, nullptr, nullptr);
      if (client < 0) return;
      const int server = ::socket(AF_INET, SOCK_STREAM, 0);
      const sockaddr_in target = Loopback(target_port_);
      std::lock_guard<std::mutex> lock(mu_);
      fds_.push_back(client);
      fds_.push_back(server);
      if (stopping_ || server < 0 ||
          ::connect(server, reinterpret_cast<const sockaddr*>(&target), sizeof(target)) != 0) {
        ::shutdown(client, SHUT_RDWR);
        continue;
      }
      pumps_.emplace_back([this, client, server] { Pump(client, server, &upstream_); });
      pumps_.emplace_back([this, client, server] { Pump(server, client, &downstream_); });
    }
  }

  // Pump copies `from` to `to` until either side closes, then closes both
  // directions so that the other pump ends too.
  void Pump(int from, int to, std::atomic<uint64_t>* count) {
    char buffer[64 << 10];
    for (;;) {
      const ssize_t n = ::recv(from, buffer, sizeof(buffer), 0);
      if (n <= 0) break;
      while (frozen_.load() && !Stopping()) {
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
      if (Stopping()) break;
      ssize_t sent = 0;
      while (sent < n) {
        const ssize_t m = ::send(to, buffer + sent, static_cast<size_t>(n - sent), MSG_NOSIGNAL);
        if (m <= 0) break;
        sent += m;
      }
      count->fetch_add(static_cast<uint64_t>(sent));
      if (sent < n) break;
    }
    ::shutdown(from, SHUT_RDWR);
    ::shutdown(to, SHUT_RDWR);
  }

  bool Stopping() {
    std::lock_guard<std::mutex> lock(mu_);
    return stopping_;
  }

  const int target_port_;
  std::atomic<bool> frozen_{false};
  int listen_fd_ = -1;
  int port_ = 0;
  std::atomic<uint64_t> upstream_{0};
  std::atomic<uint64_t> downstream_{0};
  std::mutex mu_;
  bool stopping_ = false;
  std::vector<int> fds_;
  std::vector<std::thread> pumps_;
  std::thread acceptor_;
};

}  // namespace blendseg::testing

#endif  // BLENDSEG_TESTS_SERVER_COUNTING_PROXY_H_
