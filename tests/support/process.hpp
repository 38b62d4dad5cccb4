#pragma once
// Real servers for the tests, started by the tests: a child process run
// from an argument vector (no shell), its output to a log file, and signals
// to stop, continue or kill it. Destroying it kills and reaps it.
#include <sys/types.h>

#include <functional>
#include <string>
#include <vector>

namespace deptrack::testing {

class ChildProcess {
 public:
  ChildProcess(std::vector<std::string> argv, const std::string& log_path);
  // As above, and runs `in_child` in the child, after its output went to the
  // log and before the exec: set up namespaces, resource limits or signal
  // dispositions there (system calls only, no allocation: the parent may have
  // threads). When it returns false the child exits with status 126.
  ChildProcess(std::vector<std::string> argv, const std::string& log_path,
               const std::function<bool()>& in_child);
  ~ChildProcess();
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;
  pid_t pid() const { return pid_; }
  void Stop();      // SIGSTOP
  void Continue();  // SIGCONT
  void Kill();      // SIGKILL and reap
  bool Running();   // not yet exited
  void Signal(int sig);
  // Waits at most timeout_s for it to exit; its wait status, or -1 (still
  // running: then it is killed).
  int Wait(double timeout_s);

 private:
  pid_t pid_ = -1;
};

// A TCP port on 127.0.0.1 that nothing listened on a moment ago.
int FreeTcpPort();

// A socket on 127.0.0.1 that listens and never answers (a camera whose web
// server hangs); its port in `port`. The caller closes it.
int SilentListener(int& port);

// A TCP connection to 127.0.0.1:port, or -1. The caller closes it.
int ConnectTcp(int port);

// Waits (polling, at most timeout_s) until something accepts TCP
// connections on 127.0.0.1:port; false on timeout.
bool WaitForTcpPort(int port, double timeout_s);

}  // namespace deptrack::testing
