// test_certs.h: a throwaway PKI for the TLS tests, made with the openssl
// command line in a temporary directory: one CA, a server certificate for
// the name kTestServerName only (so that connecting to 127.0.0.1 needs the
// server-name override), a client certificate from the same CA, and a
// client certificate from a second, untrusted CA. EC P-256 keys, so that
// generating all of it takes well under a second.
#ifndef BLENDSEG_TESTS_SERVER_TEST_CERTS_H_
#define BLENDSEG_TESTS_SERVER_TEST_CERTS_H_

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"

namespace blendseg::testing {

inline constexpr char kTestServerName[] = "blendseg.test";

// A certificate (or CA) and its key: PEM contents and the files holding
// them.
struct TestIdentity {
  std::string cert_pem, key_pem;
  std::string cert_file, key_file;
};

struct TestPki {
  std::filesystem::path dir;
  TestIdentity ca;
  TestIdentity server;        // signed by ca, SAN DNS:blendseg.test
  TestIdentity client;        // signed by ca, clientAuth
  TestIdentity rogue_ca;      // a CA nobody here trusts
  TestIdentity rogue_client;  // signed by rogue_ca
};

namespace internal {

inline std::string ReadAll(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

inline absl::Status Run(const std::string& command, const std::filesystem::path& dir) {
  const std::string log = (dir / "openssl.log").string();
  const std::string full = absl::StrCat("cd '", dir.string(), "' && ", command, " >>'", log,
                                        "' 2>&1 </dev/null");
  if (std::system(full.c_str()) != 0) {
    return absl::InternalError(absl::StrCat("failed: ", command, "\n", ReadAll(log)));
  }
  return absl::OkStatus();
}

inline absl::Status MakeCa(const std::filesystem::path& dir, const std::string& name) {
  return Run(absl::StrCat("openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 "
                          "-nodes -days 36500 -subj /CN=",
                          name, " -keyout ", name, ".key -out ", name,
                          ".pem -addext basicConstraints=critical,CA:TRUE "
                          "-addext keyUsage=critical,keyCertSign,cRLSign"),
             dir);
}

// MakeLeaf makes NAME.key/NAME.pem signed by CA with the extensions in
// `extensions` (one per line, openssl x509 -extfile syntax).
inline absl::Status MakeLeaf(const std::filesystem::path& dir, const std::string& name,
                             const std::string& ca, const std::string& extensions) {
  {
    std::ofstream ext(dir / (name + ".ext"));
    ext << extensions;
  }
  if (absl::Status s = Run(absl::StrCat("openssl req -newkey ec -pkeyopt "
                                        "ec_paramgen_curve:prime256v1 -nodes -subj /CN=",
                                        name, " -keyout ", name, ".key -out ", name, ".csr"),
                           dir);
      !s.ok()) {
    return s;
  }
  return Run(absl::StrCat("openssl x509 -req -days 36500 -in ", name, ".csr -CA ", ca,
                          ".pem -CAkey ", ca, ".key -CAcreateserial -out ", name,
                          ".pem -extfile ", name, ".ext"),
             dir);
}

inline TestIdentity Load(const std::filesystem::path& dir, const std::string& name) {
  TestIdentity id;
  id.cert_file = (dir / (name + ".pem")).string();
  id.key_file = (dir / (name + ".key")).string();
  id.cert_pem = ReadAll(id.cert_file);
  id.key_pem = ReadAll(id.key_file);
  return id;
}

}  // namespace internal

// MakeTestPki writes the PKI under a new directory in the temp dir (the
// caller removes `dir` when done).
inline absl::StatusOr<TestPki> MakeTestPki(const std::string& tag) {
  TestPki pki;
  pki.dir = std::filesystem::temp_directory_path() /
            absl::StrCat("blendseg_pki_", tag, "_", ::getpid());
  std::filesystem::remove_all(pki.dir);
  std::filesystem::create_directories(pki.dir);
  using internal::MakeCa;
  using internal::MakeLeaf;
  const std::string server_ext =
      absl::StrCat("subjectAltName=DNS:", kTestServerName,
                   "\nextendedKeyUsage=serverAuth\nkeyUsage=critical,digitalSignature\n");
  const std::string client_ext =
      "extendedKeyUsage=clientAuth\nkeyUsage=critical,digitalSignature\n";
  absl::Status status = MakeCa(pki.dir, "ca");
  if (status.ok()) status = MakeCa(pki.dir, "rogue_ca");
  if (status.ok()) status = MakeLeaf(pki.dir, "server", "ca", server_ext);
  if (status.ok()) status = MakeLeaf(pki.dir, "client", "ca", client_ext);
  if (status.ok()) status = MakeLeaf(pki.dir, "rogue_client", "rogue_ca", client_ext);
  if (!status.ok()) return status;
  pki.ca = internal::Load(pki.dir, "ca");
  pki.server = internal::Load(pki.dir, "server");
  pki.client = internal::Load(pki.dir, "client");
  pki.rogue_ca = internal::Load(pki.dir, "rogue_ca");
  pki.rogue_client = internal::Load(pki.dir, "rogue_client");
  return pki;
}

}  // namespace blendseg::testing

#endif  // BLENDSEG_TESTS_SERVER_TEST_CERTS_H_
