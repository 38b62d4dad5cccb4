#include "servers/file_servers.hpp"

#include <dirent.h>
#include <fcntl.h>
#include <pwd.h>
#include <sched.h>
#include <signal.h>
#include <sys/mount.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <utility>

#include "support/process.hpp"

namespace deptrack::testing {

namespace {

constexpr const char* kVsftpd = "/usr/sbin/vsftpd";
constexpr const char* kSshd = "/usr/sbin/sshd";

void Require(const char* path, const char* package) {
  if (::access(path, X_OK) != 0) {
    throw std::runtime_error(std::string(path) + " missing: apt-get install " + package);
  }
}

// A fresh folder workdir/PREFIXXXXXXX.
std::string MakeDir(const std::string& workdir, const std::string& prefix) {
  if (workdir.find_first_of(" \t\n") != std::string::npos) {
    throw std::runtime_error("file servers: workdir must not contain blanks: " + workdir);
  }
  std::string templ = workdir + "/" + prefix + "XXXXXX";
  if (::mkdtemp(templ.data()) == nullptr) {
    throw std::runtime_error("file servers: mkdtemp in " + workdir + ": " + std::strerror(errno));
  }
  return templ;
}

void MakeFolder(const std::string& path, mode_t mode) {
  if (::mkdir(path.c_str(), mode) != 0 && errno != EEXIST) {
    throw std::runtime_error("file servers: mkdir " + path + ": " + std::strerror(errno));
  }
  ::chmod(path.c_str(), mode);
}

void WriteFile(const std::string& path, const std::string& content, mode_t mode = 0644) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, mode);
  const bool ok = fd >= 0 && ::write(fd, content.data(), content.size()) ==
                                 static_cast<ssize_t>(content.size());
  if (fd >= 0) ::close(fd);
  if (!ok) throw std::runtime_error("file servers: cannot write " + path);
}

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::string Tail(const std::string& path, std::size_t bytes) {
  const std::string all = ReadAll(path);
  return all.size() <= bytes ? all : all.substr(all.size() - bytes);
}

// Runs a tool to its end (at most 60 s), its output appended to `log`;
// throws with the output when it fails.
void MustRun(const std::vector<std::string>& argv, const std::string& log) {
  ChildProcess tool(argv, log);
  const int status = tool.Wait(60);
  if (status < 0 || !WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    throw std::runtime_error("file servers: " + argv[0] + " failed (status " +
                             std::to_string(status) + "):\n" + Tail(log, 2000));
  }
}

// Whether `in_child` succeeds in a child (it sets up a mount namespace).
bool WorksInChild(const std::function<bool()>& in_child, const std::string& log) {
  ChildProcess probe({"true"}, log, in_child);
  const int status = probe.Wait(30);
  return status >= 0 && WIFEXITED(status) && WEXITSTATUS(status) == 0;
}

// For the child: reports what failed on its standard error (the log).
bool ChildFailed(const char* what) {
  const char* reason = std::strerror(errno);
  const auto put = [](const char* s) {
    if (::write(STDERR_FILENO, s, std::strlen(s)) < 0) return;
  };
  put("file servers, before exec: ");
  put(what);
  put(": ");
  put(reason);
  put("\n");
  return false;
}

// In the child: a mount namespace of its own, where `source` is
// bind-mounted over `target` (nothing of it seen outside).
bool PrivateBindMount(const char* source, const char* target) {
  if (::unshare(CLONE_NEWNS) != 0) return ChildFailed("unshare(CLONE_NEWNS)");
  if (::mount(nullptr, "/", nullptr, MS_REC | MS_PRIVATE, nullptr) != 0) {
    return ChildFailed("mount --make-rprivate /");
  }
  if (::mount(source, target, nullptr, MS_BIND, nullptr) != 0) {
    return ChildFailed("mount --bind");
  }
  return true;
}

struct ProcInfo {
  pid_t ppid = 0;
  char state = '?';
};

// From /proc/PID/stat; false when it is gone.
bool ReadProc(pid_t pid, ProcInfo& info) {
  const std::string stat = ReadAll("/proc/" + std::to_string(pid) + "/stat");
  const auto close = stat.rfind(')');
  if (close == std::string::npos || close + 4 > stat.size()) return false;
  std::istringstream rest(stat.substr(close + 2));
  rest >> info.state >> info.ppid;
  return static_cast<bool>(rest);
}

// Every process whose chain of parents leads to `root`.
std::vector<pid_t> Descendants(pid_t root) {
  std::multimap<pid_t, pid_t> children;
  if (DIR* proc = ::opendir("/proc")) {
    while (const dirent* e = ::readdir(proc)) {
      char* end = nullptr;
      const long pid = std::strtol(e->d_name, &end, 10);
      ProcInfo info;
      if (pid <= 0 || *end != '\0' || !ReadProc(static_cast<pid_t>(pid), info)) continue;
      children.emplace(info.ppid, static_cast<pid_t>(pid));
    }
    ::closedir(proc);
  }
  std::vector<pid_t> out;
  std::vector<pid_t> todo{root};
  while (!todo.empty()) {
    const pid_t p = todo.back();
    todo.pop_back();
    const auto [first, last] = children.equal_range(p);
    for (auto it = first; it != last; ++it) {
      out.push_back(it->second);
      todo.push_back(it->second);
    }
  }
  return out;
}

// Waits (at most timeout_s) until every pid is in a state `done` accepts,
// or gone.
template <typename Done>
void AwaitStates(const std::vector<pid_t>& pids, Done done, double timeout_s) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  for (;;) {
    bool all = true;
    for (const pid_t p : pids) {
      ProcInfo info;
      if (ReadProc(p, info) && !done(info.state)) all = false;
    }
    if (all || std::chrono::steady_clock::now() >= until) return;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

bool Dead(char state) { return state == 'Z' || state == 'X'; }
bool StoppedOrDead(char state) { return state == 'T' || state == 't' || Dead(state); }

std::atomic<int> pam_file_counter{0};

}  // namespace

// ---------------------------------------------------------------------------

LoopbackServer::LoopbackServer(std::string name, const std::string& workdir)
    : name_(std::move(name)), dir_(MakeDir(workdir, name_ + "-")) {
  ::chmod(dir_.c_str(), 0711);
}

LoopbackServer::~LoopbackServer() { Kill(); }

std::string LoopbackServer::log_file() const { return dir_ + "/" + name_ + ".out"; }

std::string LoopbackServer::LogTail(std::size_t bytes) const {
  std::string out = "== " + log_file() + " ==\n" + Tail(log_file(), bytes);
  for (const auto& log : extra_logs_) out += "\n== " + log + " ==\n" + Tail(log, bytes);
  return out;
}

bool LoopbackServer::Running() const { return listener_ && listener_->Running(); }

void LoopbackServer::StartOnFreePort() {
  for (int attempt = 0;; ++attempt) {
    port_ = FreeTcpPort();
    Configure();
    try {
      Start();
      return;
    } catch (const std::runtime_error&) {
      // Someone else took the port in the meantime: another one.
      const int fd = ConnectTcp(port_);
      if (fd >= 0) ::close(fd);
      if (fd < 0 || attempt >= 4) throw;
    }
  }
}

void LoopbackServer::Start() {
  if (Running()) return;
  listener_ = std::make_unique<ChildProcess>(argv_, log_file(), in_child_);
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  for (;;) {
    if (!listener_->Running()) {
      listener_.reset();
      throw std::runtime_error(name_ + " exited at its start on port " + std::to_string(port_) +
                               ":\n" + LogTail());
    }
    if (const int fd = ConnectTcp(port_); fd >= 0) {
      ::close(fd);
      return;
    }
    if (std::chrono::steady_clock::now() >= until) {
      Kill();
      throw std::runtime_error(name_ + " did not listen on port " + std::to_string(port_) +
                               " within 20 s:\n" + LogTail());
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

std::vector<pid_t> LoopbackServer::FreezeTree() {
  std::vector<pid_t> pids;
  if (!Running()) return pids;
  const pid_t root = listener_->pid();
  ::kill(root, SIGSTOP);
  pids.push_back(root);
  std::set<pid_t> seen{root};
  // Sessions may fork while being stopped: again until nothing new shows up.
  for (int round = 0; round < 100; ++round) {
    AwaitStates(pids, StoppedOrDead, 2.0);
    bool added = false;
    for (const pid_t p : Descendants(root)) {
      if (!seen.insert(p).second) continue;
      ::kill(p, SIGSTOP);
      pids.push_back(p);
      added = true;
    }
    if (!added) break;
  }
  return pids;
}

void LoopbackServer::Stop() {
  for (const pid_t p : FreezeTree()) frozen_.push_back(p);
}

void LoopbackServer::Continue() {
  if (!Running()) return;
  const pid_t root = listener_->pid();
  // Every process frozen, also those reparented away from the listener
  // since (a session whose parent ended), then whatever descends now.
  for (const pid_t p : frozen_) ::kill(p, SIGCONT);
  frozen_.clear();
  for (const pid_t p : Descendants(root)) ::kill(p, SIGCONT);
  ::kill(root, SIGCONT);
}

void LoopbackServer::KillSessions() {
  std::vector<pid_t> pids = FreezeTree();
  if (pids.empty()) return;
  const std::vector<pid_t> sessions(pids.begin() + 1, pids.end());
  for (const pid_t p : sessions) ::kill(p, SIGKILL);
  AwaitStates(sessions, Dead, 10.0);
  // Then the listener reaps them; the rest of the tree goes on.
  ::kill(pids.front(), SIGCONT);
}

void LoopbackServer::Kill() {
  if (!listener_) return;
  std::vector<pid_t> pids = FreezeTree();
  for (const pid_t p : pids) ::kill(p, SIGKILL);
  listener_->Kill();  // and reaped
  listener_.reset();
  // Gone (or zombies, which hold no sockets): the port is free again.
  AwaitStates(pids, Dead, 10.0);
}

// ---------------------------------------------------------------------------

VsftpdServer::VsftpdServer(const std::string& workdir, FtpServerOptions options)
    : LoopbackServer("vsftpd", workdir), options_(std::move(options)) {
  try {
    Require(kVsftpd, "vsftpd");
    // The FTP user changes into root() as itself: it must get through.
    struct stat st {};
    if (::stat(workdir.c_str(), &st) == 0 && (st.st_mode & S_IXOTH) == 0) {
      ::chmod(workdir.c_str(), (st.st_mode & 07777) | S_IXOTH);
    }
    const passwd* ftp = ::getpwnam("ftp");
    if (ftp == nullptr) ftp = ::getpwnam("nobody");
    if (ftp == nullptr) throw std::runtime_error("vsftpd: no user ftp or nobody");
    const std::string guest = ftp->pw_name;
    MakeFolder(root(), 0755);
    if (::chown(root().c_str(), ftp->pw_uid, ftp->pw_gid) != 0) {
      throw std::runtime_error("vsftpd: chown " + root() + ": " + std::strerror(errno));
    }
    MakeFolder(dir() + "/empty", 0555);
    const std::string tools_log = dir() + "/tools.log";

    // The password check: pam_userdb against a Berkeley DB (made with perl's
    // DB_File: Debian has no db_load by default); pam_exec cannot do it,
    // vsftpd's SIGCHLD handler hangs the login when its helper exits.
    MustRun({"perl", "-MDB_File", "-MFcntl", "-e",
             "tie(my %h, 'DB_File', $ARGV[0], O_RDWR|O_CREAT|O_TRUNC, 0600, $DB_HASH)"
             " or die \"cannot create $ARGV[0]: $!\\n\"; $h{$ARGV[1]} = $ARGV[2]; untie %h;",
             dir() + "/users.db", options_.user, options_.password},
            tools_log);
    const std::string pam_config =
        options_.refuse_login ? "auth requisite pam_deny.so\naccount required pam_deny.so\n"
                                "session required pam_deny.so\n"
                              : "auth required pam_userdb.so db=" + dir() +
                                    "/users crypt=none\naccount required pam_permit.so\n"
                                    "session required pam_permit.so\n";
    pam_dir_ = dir() + "/pam.d";
    MakeFolder(pam_dir_, 0755);
    pam_service_ = "deptrack-test-ftp";
    WriteFile(pam_dir_ + "/" + pam_service_, pam_config);

    const rlim_t limit = static_cast<rlim_t>(options_.max_file_bytes);
    const auto limits = [limit]() {
      if (limit == 0) return true;
      ::signal(SIGXFSZ, SIG_IGN);
      const rlimit r{limit, limit};
      return ::setrlimit(RLIMIT_FSIZE, &r) == 0 || ChildFailed("setrlimit(RLIMIT_FSIZE)");
    };
    const auto bind_pam = [source = pam_dir_]() {
      return PrivateBindMount(source.c_str(), "/etc/pam.d");
    };
    if (WorksInChild(bind_pam, dir() + "/probe.log")) {
      in_child_ = [bind_pam, limits]() { return bind_pam() && limits(); };
    } else {
      // No mount namespace here: a service file of a unique name in the
      // system's /etc/pam.d, removed by the destructor.
      pam_service_ = "deptrack-test-ftp-" + std::to_string(::getpid()) + "-" +
                     std::to_string(pam_file_counter++);
      const std::string path = "/etc/pam.d/" + pam_service_;
      const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
      if (fd < 0) throw std::runtime_error("vsftpd: cannot create " + path);
      system_pam_file_ = path;
      const bool ok = ::write(fd, pam_config.data(), pam_config.size()) ==
                      static_cast<ssize_t>(pam_config.size());
      ::close(fd);
      if (!ok) throw std::runtime_error("vsftpd: cannot write " + path);
      in_child_ = limits;
    }

    argv_ = {kVsftpd, dir() + "/vsftpd.conf"};
    if (options_.tls) {
      MustRun(
          {"openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
           "-nodes", "-keyout", dir() + "/key.pem", "-out", ca_file(), "-days", "3650", "-subj",
           "/CN=127.0.0.1", "-addext", "subjectAltName=IP:127.0.0.1,DNS:localhost"},
          tools_log);
      if (!options_.tls13) {
        WriteFile(dir() + "/openssl.cnf",
                  "openssl_conf = deptrack_init\n[deptrack_init]\nssl_conf = deptrack_ssl\n"
                  "[deptrack_ssl]\nsystem_default = deptrack_tls\n[deptrack_tls]\n"
                  "MaxProtocol = TLSv1.2\n");
        argv_ = {"/usr/bin/env", "OPENSSL_CONF=" + dir() + "/openssl.cnf", kVsftpd,
                 dir() + "/vsftpd.conf"};
      }
    }
    extra_logs_ = {dir() + "/vsftpd.log"};
    guest_line_ = "guest_username=" + guest + "\n";
    StartOnFreePort();
  } catch (...) {
    Kill();
    if (!system_pam_file_.empty()) ::unlink(system_pam_file_.c_str());
    throw;
  }
}

VsftpdServer::~VsftpdServer() {
  Kill();
  if (!system_pam_file_.empty()) ::unlink(system_pam_file_.c_str());
}

std::string VsftpdServer::url() const { return "ftp://127.0.0.1:" + std::to_string(port()) + "/"; }

void VsftpdServer::Configure() {
  std::string c =
      "listen=YES\nlisten_ipv6=NO\nbackground=NO\nlisten_address=127.0.0.1\n"
      "listen_port=" +
      std::to_string(port()) +
      "\n"
      "run_as_launching_user=NO\n"
      "anonymous_enable=NO\nlocal_enable=YES\nguest_enable=YES\n" +
      guest_line_ +
      "virtual_use_local_privs=YES\n"
      "local_root=" +
      root() +
      "\n"
      "chroot_local_user=NO\nwrite_enable=YES\nlocal_umask=022\nfile_open_mode=0666\n"
      "delete_failed_uploads=NO\n"
      // A session frozen by Stop() and continued can stay wedged (its
      // SIGCHLD handling takes the continue for an exit) holding its
      // upload's lock: without locks the next session's STOR goes on.
      "lock_upload_files=NO\n"
      "pam_service_name=" +
      pam_service_ +
      "\n"
      "session_support=NO\nuserlist_enable=NO\ntcp_wrappers=NO\n"
      "secure_chroot_dir=" +
      dir() +
      "/empty\n"
      "seccomp_sandbox=NO\nisolate=NO\nisolate_network=NO\n"
      "pasv_enable=YES\nport_enable=YES\nconnect_from_port_20=NO\ndirmessage_enable=NO\n"
      "max_clients=0\nmax_per_ip=0\n"
      "syslog_enable=NO\nxferlog_enable=YES\nxferlog_std_format=NO\ndual_log_enable=YES\n"
      "log_ftp_protocol=YES\n"
      "xferlog_file=" +
      dir() + "/xferlog\nvsftpd_log_file=" + dir() + "/vsftpd.log\n";
  if (options_.tls) {
    c += "ssl_enable=YES\nrsa_cert_file=" + ca_file() + "\nrsa_private_key_file=" + dir() +
         "/key.pem\n"
         "allow_anon_ssl=NO\nforce_local_logins_ssl=YES\nforce_local_data_ssl=YES\n"
         "require_ssl_reuse=NO\nssl_request_cert=NO\nssl_ciphers=HIGH\n"
         "ssl_tlsv1=YES\nssl_sslv2=NO\nssl_sslv3=NO\n";
  }
  WriteFile(dir() + "/vsftpd.conf", c, 0600);
}

// ---------------------------------------------------------------------------

SshdServer::SshdServer(const std::string& workdir, SftpServerOptions options)
    : LoopbackServer("sshd", workdir), options_(options) {
  try {
    Require(kSshd, "openssh-server");
    const passwd* me = ::getpwuid(::geteuid());
    if (me == nullptr) throw std::runtime_error("sshd: no passwd entry for the current user");
    user_ = me->pw_name;
    MakeFolder(root(), 0755);
    const std::string tools_log = dir() + "/tools.log";
    const auto keygen = [&](const std::string& file, const std::string& comment) {
      MustRun({"ssh-keygen", "-q", "-t", "ed25519", "-N", "", "-C", comment, "-f", file},
              tools_log);
    };
    keygen(dir() + "/host_key", "deptrack-test-host");
    keygen(private_key(), "deptrack-test-client");
    std::string authorized = ReadAll(public_key());
    if (!options_.accept_key) {
      keygen(dir() + "/other_key", "deptrack-test-other");
      authorized = ReadAll(dir() + "/other_key.pub");
    }
    WriteFile(dir() + "/authorized_keys", authorized, 0600);

    const std::string fingerprint = dir() + "/host_key.sha256";
    MustRun({"ssh-keygen", "-l", "-E", "sha256", "-f", dir() + "/host_key.pub"}, fingerprint);
    std::istringstream fp(ReadAll(fingerprint));
    std::string bits;
    fp >> bits >> host_key_sha256_;
    if (host_key_sha256_.rfind("SHA256:", 0) != 0) {
      throw std::runtime_error("sshd: unexpected fingerprint: " + ReadAll(fingerprint));
    }
    host_key_sha256_.erase(0, 7);
    while (!host_key_sha256_.empty() && host_key_sha256_.back() == '=') {
      host_key_sha256_.pop_back();
    }

    // The privilege separation folder sshd insists on.
    struct stat st {};
    if (::stat("/run/sshd", &st) != 0) {
      run_dir_ = dir() + "/run";
      MakeFolder(run_dir_, 0755);
      MakeFolder(run_dir_ + "/sshd", 0755);
      const auto bind_run = [source = run_dir_]() {
        return PrivateBindMount(source.c_str(), "/run");
      };
      if (WorksInChild(bind_run, dir() + "/probe.log")) {
        in_child_ = bind_run;
      } else {
        MakeFolder("/run/sshd", 0755);
      }
    }
    argv_ = {kSshd, "-D", "-e", "-f", dir() + "/sshd_config"};
    StartOnFreePort();
  } catch (...) {
    Kill();
    throw;
  }
}

SshdServer::~SshdServer() { Kill(); }

std::string SshdServer::url() const {
  return "sftp://127.0.0.1:" + std::to_string(port()) + root() + "/";
}

void SshdServer::Configure() {
  const auto quoted = [](const std::string& s) { return "\"" + s + "\""; };
  WriteFile(dir() + "/sshd_config",
            "Port " + std::to_string(port()) +
                "\n"
                "ListenAddress 127.0.0.1\nAddressFamily inet\n"
                "HostKey " +
                quoted(dir() + "/host_key") + "\nAuthorizedKeysFile " +
                quoted(dir() + "/authorized_keys") + "\nPidFile " + quoted(dir() + "/sshd.pid") +
                "\n"
                "PubkeyAuthentication yes\nPasswordAuthentication no\n"
                "KbdInteractiveAuthentication no\nPermitRootLogin prohibit-password\n"
                "StrictModes no\nUsePAM no\nUseDNS no\nPrintMotd no\nPrintLastLog no\n"
                "X11Forwarding no\nAllowTcpForwarding no\nAllowAgentForwarding no\n"
                "PermitTTY no\nMaxStartups 100\nMaxSessions 20\nLogLevel VERBOSE\n"
                "Subsystem sftp internal-sftp\n",
            0600);
  std::istringstream pub(ReadAll(dir() + "/host_key.pub"));
  std::string type, key;
  pub >> type >> key;
  WriteFile(known_hosts(), "[127.0.0.1]:" + std::to_string(port()) + " " + type + " " + key + "\n");
}

}  // namespace deptrack::testing
