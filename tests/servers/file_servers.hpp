#pragma once
// The real file servers the outbox's tests upload to, started by the tests
// themselves: Debian's vsftpd for FTP and explicit FTPS, OpenSSH's sshd for
// SFTP. Each runs in the foreground on 127.0.0.1 on a free high port, with
// its configuration, keys, logs and upload folder in a fresh folder of its
// own under the given workdir; destroying it kills its whole process tree.
//
// Needs root (as the tests run), /usr/sbin/vsftpd, /usr/sbin/sshd,
// ssh-keygen, openssl and perl's DB_File (Debian's perl) on the machine.
//
// Nothing on the system is left changed, with two fallbacks for machines
// where a process may not get a mount namespace of its own (unshare(2)
// refused, e.g. a container without CAP_SYS_ADMIN):
//  - vsftpd's PAM service lives in the workdir and is bind-mounted over
//    /etc/pam.d inside vsftpd's private mount namespace; the fallback writes
//    /etc/pam.d/deptrack-test-ftp-<pid>-<n> and removes it in the destructor.
//  - sshd needs its privilege separation folder /run/sshd: when it is missing,
//    a folder of the workdir is bind-mounted over /run inside sshd's private
//    mount namespace; the fallback creates /run/sshd (and leaves it: Debian's
//    own runtime folder, on tmpfs, which other tests may be using).
//
// Signals go to the process tree: the listener and the per-connection
// session processes it forked (found through /proc by parent pid).
#include <sys/types.h>

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace deptrack::testing {

class ChildProcess;

// What both servers share: a listener on a fixed loopback port and its
// process tree. Not used on its own.
class LoopbackServer {
 public:
  virtual ~LoopbackServer();
  LoopbackServer(const LoopbackServer&) = delete;
  LoopbackServer& operator=(const LoopbackServer&) = delete;

  // The TCP port on 127.0.0.1; the same across Kill() and Start().
  int port() const { return port_; }
  // The folder of this server's configuration, keys and logs.
  const std::string& dir() const { return dir_; }
  // The file the server's own standard output and error go to.
  std::string log_file() const;
  // The last `bytes` of the server's logs, for failure messages.
  std::string LogTail(std::size_t bytes = 3000) const;

  // SIGSTOP the listener and every session process (a server frozen, e.g.
  // mid-upload): connections are still accepted by the kernel, nothing
  // answers. Continue() undoes it.
  void Stop();
  // SIGCONT them all.
  void Continue();
  // SIGKILL the per-connection session processes only (transfers cut off:
  // an upload in progress stays truncated on disk); the listener goes on
  // accepting new connections.
  void KillSessions();
  // SIGKILL the listener and all sessions (the server down: connections to
  // the port are refused). Idempotent.
  void Kill();
  // Starts the server again after Kill(), on the same port with the same
  // configuration and folder, and waits until it accepts connections.
  // Nothing when it runs. Throws std::runtime_error (with the log's tail)
  // when it does not come up.
  void Start();
  // The listener runs (not killed, not exited).
  bool Running() const;

 protected:
  LoopbackServer(std::string name, const std::string& workdir);
  // Writes the configuration for port(); called each time a port is picked
  // (Start() after Kill() reuses the configuration).
  virtual void Configure() = 0;
  // Picks a free port, configures and starts (a few tries: the port may be
  // taken between picking it and the server binding it).
  void StartOnFreePort();
  // The log files LogTail() reads, after log_file().
  std::vector<std::string> extra_logs_;
  // How the listener is run, and what runs in its child before the exec.
  std::vector<std::string> argv_;
  std::function<bool()> in_child_;

 private:
  // The listener and its descendants, all SIGSTOPped (pids, listener first).
  std::vector<pid_t> FreezeTree();

  std::string name_;
  std::string dir_;
  int port_ = 0;
  std::unique_ptr<ChildProcess> listener_;
  std::vector<pid_t> frozen_;  // by Stop(), for Continue()
};

struct FtpServerOptions {
  // Explicit FTPS (ftp:// and AUTH TLS, i.e. CURLOPT_USE_SSL=CURLUSESSL_ALL)
  // with a self-signed certificate for 127.0.0.1 (see ca_file()); logins and
  // data connections without TLS are refused (530).
  bool tls = false;
  // With tls: false caps the server at TLS 1.2 (an OPENSSL_CONF with
  // MaxProtocol for vsftpd); true lets OpenSSL negotiate TLS 1.3. With TLS
  // 1.3 libcurl 7.88's FTPS upload race shows: uploads often end in "426
  // Failure reading network stream" (curl 18), e.g. 7 of 10 300 kB uploads
  // here; with the client or the server at TLS 1.2 none did.
  bool tls13 = true;
  // The one login: a real check (PAM pam_userdb against a Berkeley DB made
  // in the server's folder): any other user or password gets 530 (curl:
  // CURLE_LOGIN_DENIED, 67). Not "ftp" or "anonymous" (vsftpd's anonymous
  // names, refused).
  std::string user = "deptrack";
  std::string password = "outbox-secret";
  // Every login refused with 530 (the PAM service denies), even a right one.
  bool refuse_login = false;
  // 0: no limit. Else the server cannot write a file beyond this many bytes
  // (a "server disk full"): vsftpd runs with RLIMIT_FSIZE at this value and
  // SIGXFSZ ignored, so the write fails with EFBIG, vsftpd answers "451
  // Failure writing to local file." (curl: exit 18 or 25) and keeps the
  // first max_file_bytes bytes on disk. vsftpd's own log files fall under
  // the limit too: keep it well above a few kB.
  std::uint64_t max_file_bytes = 0;
};

// vsftpd (`/usr/sbin/vsftpd CONFIG`, listen=YES, background=NO). All logins
// map to one system user (guest_username: "ftp", or "nobody" without it)
// whose home is root(); uploads land there, owned by that user, umask 022.
// Every command is allowed (STOR, APPE, SIZE, RNFR/RNTO, DELE, MKD, ...);
// failed uploads are left on disk (delete_failed_uploads=NO). Passive ports:
// vsftpd's own pick (a random free port per transfer). The protocol log is
// dir()/vsftpd.log, transfers in dir()/xferlog.
// The workdir gets o+x (search permission) added when missing, since the
// FTP user must reach root() below it.
class VsftpdServer : public LoopbackServer {
 public:
  // Starts it and waits until it accepts connections; throws
  // std::runtime_error with the log's tail if it does not.
  VsftpdServer(const std::string& workdir, FtpServerOptions options = {});
  ~VsftpdServer() override;

  // The folder where uploads land: the login's home, writable; a file
  // uploaded to url() + "NAME" is root() + "/NAME".
  std::string root() const { return dir() + "/root"; }
  // "ftp://127.0.0.1:PORT/".
  std::string url() const;
  // The server's self-signed certificate (PEM), for CURLOPT_CAINFO; its
  // subjectAltName is IP 127.0.0.1 and DNS localhost. Only with tls.
  std::string ca_file() const { return dir() + "/cert.pem"; }
  const FtpServerOptions& options() const { return options_; }

 private:
  void Configure() override;

  FtpServerOptions options_;
  std::string pam_service_;
  std::string system_pam_file_;  // the fallback's file under /etc/pam.d
  std::string pam_dir_;          // bind-mounted over /etc/pam.d
  std::string guest_line_;       // "guest_username=USER\n": the system user
};

struct SftpServerOptions {
  // false: authorized_keys holds another key, so private_key() is refused
  // (curl: CURLE_LOGIN_DENIED, 67).
  bool accept_key = true;
};

// OpenSSH's sshd (`/usr/sbin/sshd -D -e -f CONFIG`) with `Subsystem sftp
// internal-sftp`, public key authentication only, UsePAM no, an ed25519
// host key. Its log (LogLevel VERBOSE) is log_file().
// OpenSSH's SFTP rename onto an existing file fails (SFTP v3 rename: curl's
// "rename a b" quote gives CURLE_QUOTE_ERROR, 21).
class SshdServer : public LoopbackServer {
 public:
  // Starts it and waits until it accepts connections; throws
  // std::runtime_error with the log's tail if it does not.
  SshdServer(const std::string& workdir, SftpServerOptions options = {});
  ~SshdServer() override;

  // An absolute folder, writable by user(); a file uploaded to url() +
  // "NAME" is root() + "/NAME".
  std::string root() const { return dir() + "/root"; }
  // "sftp://127.0.0.1:PORT" + root() + "/".
  std::string url() const;
  // The login: the user running the tests (root: PermitRootLogin
  // prohibit-password).
  std::string user() const { return user_; }
  // The client's ed25519 key pair (OpenSSH format, no passphrase), for
  // CURLOPT_SSH_PRIVATE_KEYFILE and CURLOPT_SSH_PUBLIC_KEYFILE.
  std::string private_key() const { return dir() + "/client_key"; }
  std::string public_key() const { return dir() + "/client_key.pub"; }
  // The host key's SHA-256 fingerprint as CURLOPT_SSH_HOST_PUBLIC_KEY_SHA256
  // (and curl's --hostpubsha256) want it: base64, no "SHA256:" prefix, no
  // '=' padding.
  std::string host_key_sha256() const { return host_key_sha256_; }
  // A known_hosts file with the host key for [127.0.0.1]:PORT, for
  // CURLOPT_SSH_KNOWNHOSTS.
  std::string known_hosts() const { return dir() + "/known_hosts"; }

 private:
  void Configure() override;

  SftpServerOptions options_;
  std::string user_;
  std::string host_key_sha256_;
  std::string run_dir_;  // bind-mounted over /run when /run/sshd is missing
};

}  // namespace deptrack::testing
