// The file servers' harness against the curl command line: uploads land
// byte for byte, logins are really checked, and the failure knobs (a full
// disk, a frozen, killed or restarted server, cut sessions) do what they say.
#include "servers/file_servers.hpp"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "support/process.hpp"

namespace deptrack::testing {
namespace {

namespace fs = std::filesystem;

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// The size of a file, or -1 when there is none.
long long SizeOf(const std::string& path) {
  std::error_code ec;
  const auto size = fs::file_size(path, ec);
  return ec ? -1 : static_cast<long long>(size);
}

struct CurlResult {
  int exit_code = -1;  // curl's exit code; -1: did not exit by itself
  std::string output;  // its standard output and error
};

class FileServersTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string templ = fs::path(::testing::TempDir()) / "file_servers_XXXXXX";
    ASSERT_NE(::mkdtemp(templ.data()), nullptr);
    workdir_ = templ;
    // curl's own HOME: no ~/.curlrc, ~/.netrc or ~/.ssh/known_hosts of the
    // machine's.
    home_ = workdir_ + "/home";
    fs::create_directories(home_ + "/.ssh");
  }
  void TearDown() override { fs::remove_all(workdir_); }

  // A file of `size` pseudo-random bytes in the workdir.
  std::string Payload(const std::string& name, std::size_t size) {
    std::mt19937 random(static_cast<unsigned>(size) + 17);
    std::string data(size, '\0');
    for (auto& c : data) c = static_cast<char>(random());
    const std::string path = workdir_ + "/" + name;
    std::ofstream(path, std::ios::binary) << data;
    return path;
  }

  std::vector<std::string> CurlArgv(const std::vector<std::string>& args) {
    std::vector<std::string> argv{"/usr/bin/env", "HOME=" + home_, "curl", "-q", "-sS"};
    argv.insert(argv.end(), args.begin(), args.end());
    return argv;
  }

  // Runs the curl command line to its end (at most timeout_s).
  CurlResult Curl(const std::vector<std::string>& args, double timeout_s = 60) {
    const std::string log = workdir_ + "/curl-" + std::to_string(++runs_) + ".log";
    ChildProcess curl(CurlArgv(args), log);
    const int status = curl.Wait(timeout_s);
    CurlResult r;
    r.exit_code = status >= 0 && WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    r.output = ReadAll(log);
    return r;
  }

  // Starts curl and returns at once; its output in `log`.
  std::unique_ptr<ChildProcess> CurlInBackground(const std::vector<std::string>& args,
                                                 const std::string& log) {
    return std::make_unique<ChildProcess>(CurlArgv(args), log);
  }

  static std::string FtpUrl(const VsftpdServer& s, const std::string& name,
                            const std::string& password = "") {
    const auto& o = s.options();
    return "ftp://" + o.user + ":" + (password.empty() ? o.password : password) +
           "@127.0.0.1:" + std::to_string(s.port()) + "/" + name;
  }
  static std::vector<std::string> TlsArgs(const VsftpdServer& s) {
    return {"--ssl-reqd", "--cacert", s.ca_file()};
  }
  static std::string SftpUrl(const SshdServer& s, const std::string& name) {
    return "sftp://" + s.user() + "@127.0.0.1:" + std::to_string(s.port()) + s.root() + "/" + name;
  }
  static std::vector<std::string> KeyArgs(const SshdServer& s) {
    return {"--key",        s.private_key(),   "--pubkey",
            s.public_key(), "--hostpubsha256", s.host_key_sha256()};
  }
  static std::vector<std::string> Join(std::vector<std::string> a,
                                       const std::vector<std::string>& b) {
    a.insert(a.end(), b.begin(), b.end());
    return a;
  }

  // Waits (generously) until `path` has more than zero bytes.
  static bool AwaitBytes(const std::string& path) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    while (std::chrono::steady_clock::now() < until) {
      if (SizeOf(path) > 0) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
  }

  std::string workdir_;
  std::string home_;
  int runs_ = 0;
};

// --- FTP -------------------------------------------------------------------

TEST_F(FileServersTest, FtpUploadLandsByteIdenticalInRoot) {
  VsftpdServer server(workdir_, {});
  EXPECT_EQ(server.url(), "ftp://127.0.0.1:" + std::to_string(server.port()) + "/");
  const std::string file = Payload("upload.zip", 200000);
  const CurlResult r = Curl({"-T", file, FtpUrl(server, "name.zip")});
  ASSERT_EQ(r.exit_code, 0) << r.output << server.LogTail();
  EXPECT_EQ(ReadAll(server.root() + "/name.zip"), ReadAll(file));
}

TEST_F(FileServersTest, FtpWrongPasswordOrUserIsRefused) {
  VsftpdServer server(workdir_, {});
  const std::string file = Payload("upload.zip", 1000);
  const CurlResult wrong = Curl({"-T", file, FtpUrl(server, "a.zip", "not-the-password")});
  EXPECT_EQ(wrong.exit_code, 67) << wrong.output;
  EXPECT_NE(wrong.output.find("530"), std::string::npos) << wrong.output;
  const std::string prefix = server.options().password.substr(0, 3);
  EXPECT_EQ(Curl({"-T", file, FtpUrl(server, "a.zip", prefix)}).exit_code, 67);
  const std::string other_user = "ftp://someone:" + server.options().password +
                                 "@127.0.0.1:" + std::to_string(server.port()) + "/a.zip";
  EXPECT_EQ(Curl({"-T", file, other_user}).exit_code, 67);
  EXPECT_EQ(SizeOf(server.root() + "/a.zip"), -1);
  // The right one still gets in.
  EXPECT_EQ(Curl({"-T", file, FtpUrl(server, "a.zip")}).exit_code, 0);
}

TEST_F(FileServersTest, FtpRefuseLoginRefusesEvenTheRightPassword) {
  FtpServerOptions options;
  options.refuse_login = true;
  VsftpdServer server(workdir_, options);
  const CurlResult r = Curl({"-T", Payload("upload.zip", 1000), FtpUrl(server, "a.zip")});
  EXPECT_EQ(r.exit_code, 67) << r.output;
  EXPECT_EQ(SizeOf(server.root() + "/a.zip"), -1);
}

TEST_F(FileServersTest, FtpRenameAndSize) {
  VsftpdServer server(workdir_, {});
  const std::string file = Payload("upload.zip", 12345);
  // Uploaded under a temporary name, renamed after the transfer.
  const CurlResult r =
      Curl({"-T", file, FtpUrl(server, "a.part"), "-Q", "-RNFR a.part", "-Q", "-RNTO a.zip"});
  ASSERT_EQ(r.exit_code, 0) << r.output << server.LogTail();
  EXPECT_EQ(SizeOf(server.root() + "/a.part"), -1);
  EXPECT_EQ(ReadAll(server.root() + "/a.zip"), ReadAll(file));
  // A rename on its own (before a HEAD-like request).
  const CurlResult rename =
      Curl({"-I", FtpUrl(server, ""), "-Q", "RNFR a.zip", "-Q", "RNTO b.zip"});
  ASSERT_EQ(rename.exit_code, 0) << rename.output;
  EXPECT_EQ(SizeOf(server.root() + "/b.zip"), 12345);
  // SIZE.
  const CurlResult size = Curl({"-I", FtpUrl(server, "b.zip")});
  ASSERT_EQ(size.exit_code, 0) << size.output;
  EXPECT_NE(size.output.find("Content-Length: 12345"), std::string::npos) << size.output;
  EXPECT_NE(Curl({"-I", FtpUrl(server, "missing.zip")}).exit_code, 0);
}

// --- FTPS ------------------------------------------------------------------

TEST_F(FileServersTest, FtpsUploadRenameSizeAndPlainIsRefused) {
  FtpServerOptions options;
  options.tls = true;
  // At most TLS 1.2: with TLS 1.3 curl 7.88's uploads race (426, see below).
  options.tls13 = false;
  VsftpdServer server(workdir_, options);
  const std::string file = Payload("upload.zip", 300000);
  const CurlResult r = Curl(Join(TlsArgs(server), {"-T", file, FtpUrl(server, "a.part"), "-Q",
                                                   "-RNFR a.part", "-Q", "-RNTO a.zip"}));
  ASSERT_EQ(r.exit_code, 0) << r.output << server.LogTail();
  EXPECT_EQ(ReadAll(server.root() + "/a.zip"), ReadAll(file));
  const CurlResult size = Curl(Join(TlsArgs(server), {"-I", FtpUrl(server, "a.zip")}));
  ASSERT_EQ(size.exit_code, 0) << size.output;
  EXPECT_NE(size.output.find("Content-Length: 300000"), std::string::npos) << size.output;

  EXPECT_EQ(Curl(Join(TlsArgs(server), {"-T", file, FtpUrl(server, "b.zip", "wrong")})).exit_code,
            67);
  // Without TLS: the login is refused.
  const CurlResult plain = Curl({"-T", file, FtpUrl(server, "c.zip")});
  EXPECT_EQ(plain.exit_code, 67) << plain.output;
  // Without the certificate: not trusted.
  const CurlResult untrusted = Curl({"--ssl-reqd", "-T", file, FtpUrl(server, "d.zip")});
  EXPECT_EQ(untrusted.exit_code, 60) << untrusted.output;
  EXPECT_EQ(SizeOf(server.root() + "/b.zip"), -1);
  EXPECT_EQ(SizeOf(server.root() + "/c.zip"), -1);
  EXPECT_EQ(SizeOf(server.root() + "/d.zip"), -1);
}

TEST_F(FileServersTest, FtpsTls13OrCappedAtTls12) {
  const std::string file = Payload("upload.zip", 300000);
  for (const bool tls13 : {true, false}) {
    FtpServerOptions options;
    options.tls = true;
    options.tls13 = tls13;
    VsftpdServer server(workdir_, options);
    std::ofstream(server.root() + "/there.zip") << "12345";
    // No upload with TLS 1.3: curl 7.88 races there (its upload often ends
    // in "426 Failure reading network stream", 300 kB ones most of the time).
    const CurlResult r =
        Curl(Join(TlsArgs(server),
                  tls13 ? std::vector<std::string>{"-v", "-I", FtpUrl(server, "there.zip")}
                        : std::vector<std::string>{"-v", "-T", file, FtpUrl(server, "a.zip")}));
    ASSERT_EQ(r.exit_code, 0) << r.output << server.LogTail();
    EXPECT_NE(
        r.output.find(tls13 ? "SSL connection using TLSv1.3" : "SSL connection using TLSv1.2"),
        std::string::npos)
        << r.output;
    if (!tls13) {
      EXPECT_EQ(ReadAll(server.root() + "/a.zip"), ReadAll(file));
    }
  }
}

// --- Failures --------------------------------------------------------------

TEST_F(FileServersTest, FtpMaxFileBytesFailsABiggerUpload) {
  FtpServerOptions options;
  options.max_file_bytes = 100000;
  VsftpdServer server(workdir_, options);
  const std::string small = Payload("small.zip", 60000);
  ASSERT_EQ(Curl({"-T", small, FtpUrl(server, "small.zip")}).exit_code, 0);
  EXPECT_EQ(ReadAll(server.root() + "/small.zip"), ReadAll(small));

  const CurlResult big = Curl({"-T", Payload("big.zip", 300000), FtpUrl(server, "big.zip")});
  EXPECT_NE(big.exit_code, 0) << big.output;
  // The server's 451, or, when vsftpd closes the data connection before
  // curl reads the reply, curl's broken pipe (exit 55): refused either way.
  EXPECT_TRUE(big.output.find("451") != std::string::npos || big.exit_code == 55) << big.output;
  EXPECT_EQ(SizeOf(server.root() + "/big.zip"), 100000);  // what fitted stays
}

TEST_F(FileServersTest, FtpKillThenStartOnTheSamePort) {
  VsftpdServer server(workdir_, {});
  const int port = server.port();
  const std::string file = Payload("upload.zip", 50000);
  ASSERT_EQ(Curl({"-T", file, FtpUrl(server, "a.zip")}).exit_code, 0);
  server.Kill();
  EXPECT_FALSE(server.Running());
  EXPECT_EQ(Curl({"-T", file, FtpUrl(server, "b.zip")}).exit_code, 7);  // refused
  server.Start();
  EXPECT_EQ(server.port(), port);
  const CurlResult r = Curl({"-T", file, FtpUrl(server, "c.zip")});
  ASSERT_EQ(r.exit_code, 0) << r.output << server.LogTail();
  EXPECT_EQ(ReadAll(server.root() + "/c.zip"), ReadAll(file));
  EXPECT_EQ(SizeOf(server.root() + "/a.zip"), 50000);
}

TEST_F(FileServersTest, FtpStopThenContinue) {
  VsftpdServer server(workdir_, {});
  const std::string file = Payload("upload.zip", 50000);
  server.Stop();
  const CurlResult frozen = Curl({"--max-time", "3", "-T", file, FtpUrl(server, "a.zip")});
  EXPECT_EQ(frozen.exit_code, 28) << frozen.output;
  server.Continue();
  const CurlResult r = Curl({"-T", file, FtpUrl(server, "b.zip")});
  ASSERT_EQ(r.exit_code, 0) << r.output << server.LogTail();
  EXPECT_EQ(ReadAll(server.root() + "/b.zip"), ReadAll(file));
}

TEST_F(FileServersTest, FtpKillSessionsCutsAnUploadAndTheListenerStays) {
  VsftpdServer server(workdir_, {});
  const std::string file = Payload("upload.zip", 4000000);
  const std::string log = workdir_ + "/slow.log";
  auto slow =
      CurlInBackground({"--limit-rate", "200K", "-T", file, FtpUrl(server, "slow.zip")}, log);
  ASSERT_TRUE(AwaitBytes(server.root() + "/slow.zip")) << ReadAll(log) << server.LogTail();
  server.KillSessions();
  const int status = slow->Wait(60);
  ASSERT_TRUE(WIFEXITED(status)) << status;
  EXPECT_NE(WEXITSTATUS(status), 0) << ReadAll(log);
  const long long cut = SizeOf(server.root() + "/slow.zip");
  EXPECT_GT(cut, 0);
  EXPECT_LT(cut, 4000000);
  ASSERT_TRUE(server.Running());
  const std::string small = Payload("small.zip", 1000);
  EXPECT_EQ(Curl({"-T", small, FtpUrl(server, "after.zip")}).exit_code, 0);
  EXPECT_EQ(ReadAll(server.root() + "/after.zip"), ReadAll(small));
}

// --- SFTP ------------------------------------------------------------------

TEST_F(FileServersTest, SftpUploadAndRenameButNotOntoAnExistingFile) {
  SshdServer server(workdir_);
  EXPECT_EQ(server.url(),
            "sftp://127.0.0.1:" + std::to_string(server.port()) + server.root() + "/");
  EXPECT_EQ(server.host_key_sha256().find('='), std::string::npos);
  const std::string file = Payload("upload.zip", 200000);
  const CurlResult r = Curl(Join(KeyArgs(server), {"-T", file, SftpUrl(server, "a.zip")}));
  ASSERT_EQ(r.exit_code, 0) << r.output << server.LogTail();
  EXPECT_EQ(ReadAll(server.root() + "/a.zip"), ReadAll(file));

  const std::string dir = server.root() + "/";
  const CurlResult rename =
      Curl(Join(KeyArgs(server),
                {"-I", SftpUrl(server, ""), "-Q", "rename " + dir + "a.zip " + dir + "b.zip"}));
  ASSERT_EQ(rename.exit_code, 0) << rename.output;
  EXPECT_EQ(SizeOf(dir + "a.zip"), -1);
  EXPECT_EQ(ReadAll(dir + "b.zip"), ReadAll(file));

  // OpenSSH's rename onto an existing file fails; both stay as they were.
  const std::string other = Payload("other.zip", 1000);
  ASSERT_EQ(Curl(Join(KeyArgs(server), {"-T", other, SftpUrl(server, "c.zip")})).exit_code, 0);
  const CurlResult onto = Curl(Join(KeyArgs(server), {"-I", SftpUrl(server, ""), "-Q",
                                                      "rename " + dir + "c.zip " + dir + "b.zip"}));
  EXPECT_EQ(onto.exit_code, 21) << onto.output;
  EXPECT_EQ(ReadAll(dir + "b.zip"), ReadAll(file));
  EXPECT_EQ(ReadAll(dir + "c.zip"), ReadAll(other));
}

TEST_F(FileServersTest, SftpHostKeyPinningAndKnownHosts) {
  SshdServer server(workdir_);
  const std::string file = Payload("upload.zip", 1000);
  const std::vector<std::string> keys{"--key", server.private_key(), "--pubkey",
                                      server.public_key()};
  // A wrong fingerprint: refused.
  const CurlResult wrong =
      Curl(Join(keys, {"--hostpubsha256", "AAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAA", "-T", file,
                       SftpUrl(server, "a.zip")}));
  EXPECT_NE(wrong.exit_code, 0) << wrong.output;
  EXPECT_EQ(SizeOf(server.root() + "/a.zip"), -1);
  // curl's known_hosts is HOME/.ssh/known_hosts: the harness's file works.
  fs::copy_file(server.known_hosts(), home_ + "/.ssh/known_hosts");
  const CurlResult known = Curl(Join(keys, {"-T", file, SftpUrl(server, "b.zip")}));
  ASSERT_EQ(known.exit_code, 0) << known.output << ReadAll(server.known_hosts());
  // ... and one with another key for that host does not.
  std::ofstream(home_ + "/.ssh/known_hosts", std::ios::trunc)
      << "[127.0.0.1]:" << server.port() << " " << ReadAll(server.public_key());
  EXPECT_NE(Curl(Join(keys, {"-T", file, SftpUrl(server, "c.zip")})).exit_code, 0);
  EXPECT_EQ(SizeOf(server.root() + "/c.zip"), -1);
}

TEST_F(FileServersTest, SftpRefusedKey) {
  SshdServer server(workdir_, {.accept_key = false});
  const CurlResult r =
      Curl(Join(KeyArgs(server), {"-T", Payload("upload.zip", 1000), SftpUrl(server, "a.zip")}));
  EXPECT_EQ(r.exit_code, 67) << r.output;
  EXPECT_EQ(SizeOf(server.root() + "/a.zip"), -1);
}

TEST_F(FileServersTest, SftpStopContinueKillStart) {
  SshdServer server(workdir_);
  const int port = server.port();
  const std::string file = Payload("upload.zip", 50000);
  server.Stop();
  const CurlResult frozen =
      Curl(Join(KeyArgs(server), {"--max-time", "3", "-T", file, SftpUrl(server, "a.zip")}));
  EXPECT_EQ(frozen.exit_code, 28) << frozen.output;
  server.Continue();
  ASSERT_EQ(Curl(Join(KeyArgs(server), {"-T", file, SftpUrl(server, "b.zip")})).exit_code, 0)
      << server.LogTail();
  server.Kill();
  EXPECT_EQ(Curl(Join(KeyArgs(server), {"-T", file, SftpUrl(server, "c.zip")})).exit_code, 7);
  server.Start();
  EXPECT_EQ(server.port(), port);
  const CurlResult r = Curl(Join(KeyArgs(server), {"-T", file, SftpUrl(server, "d.zip")}));
  ASSERT_EQ(r.exit_code, 0) << r.output << server.LogTail();
  EXPECT_EQ(ReadAll(server.root() + "/d.zip"), ReadAll(file));
}

TEST_F(FileServersTest, SftpKillSessionsCutsAnUploadAndTheListenerStays) {
  SshdServer server(workdir_);
  const std::string file = Payload("upload.zip", 4000000);
  const std::string log = workdir_ + "/slow.log";
  auto slow = CurlInBackground(
      Join(KeyArgs(server), {"--limit-rate", "200K", "-T", file, SftpUrl(server, "slow.zip")}),
      log);
  ASSERT_TRUE(AwaitBytes(server.root() + "/slow.zip")) << ReadAll(log) << server.LogTail();
  server.KillSessions();
  const int status = slow->Wait(60);
  ASSERT_TRUE(WIFEXITED(status)) << status;
  EXPECT_NE(WEXITSTATUS(status), 0) << ReadAll(log);
  const long long cut = SizeOf(server.root() + "/slow.zip");
  EXPECT_GT(cut, 0);
  EXPECT_LT(cut, 4000000);
  ASSERT_TRUE(server.Running());
  const std::string small = Payload("small.zip", 1000);
  EXPECT_EQ(Curl(Join(KeyArgs(server), {"-T", small, SftpUrl(server, "after.zip")})).exit_code, 0);
  EXPECT_EQ(ReadAll(server.root() + "/after.zip"), ReadAll(small));
}

TEST_F(FileServersTest, NothingIsLeftAfterDestruction) {
  int ftp_port = 0;
  int sftp_port = 0;
  {
    FtpServerOptions options;
    options.tls = true;
    VsftpdServer ftp(workdir_, options);
    SshdServer sftp(workdir_);
    ftp_port = ftp.port();
    sftp_port = sftp.port();
    EXPECT_NE(ftp_port, sftp_port);
    EXPECT_TRUE(ftp.Running());
    EXPECT_TRUE(sftp.Running());
  }
  // The ports refuse connections: the listeners are gone.
  for (const int port : {ftp_port, sftp_port}) {
    const int fd = ConnectTcp(port);
    EXPECT_LT(fd, 0) << port;
    if (fd >= 0) ::close(fd);
  }
  // No PAM service file of the harness's left in the system's /etc/pam.d.
  for (const auto& e : fs::directory_iterator("/etc/pam.d")) {
    EXPECT_NE(e.path().filename().string().rfind("deptrack-test-ftp", 0), 0u) << e.path();
  }
}

}  // namespace
}  // namespace deptrack::testing
