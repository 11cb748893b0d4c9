#include "view_command.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>
#include <tuple>
#include <unordered_map>
#include <unordered_set>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "mesh/mesh_io.h"
#include "view_assets.h"

namespace blendseg::client {
namespace {

namespace fs = std::filesystem;

absl::StatusOr<std::string> ReadTextFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot open ", path));
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return absl::DataLossError(absl::StrCat("cannot read ", path));
  return text.str();
}

// JsonStringAfter finds `"key": "value"` after position `from` of a JSON
// text written by JsonWriter and returns the unescaped value (ASCII \u
// escapes only); nullopt when absent.
std::optional<std::string> JsonStringAfter(const std::string& json, const std::string& key,
                                           size_t from) {
  const std::string needle = absl::StrCat("\"", key, "\":");
  size_t at = json.find(needle, from);
  if (at == std::string::npos) return std::nullopt;
  at += needle.size();
  while (at < json.size() && json[at] == ' ') ++at;
  if (at >= json.size() || json[at] != '"') return std::nullopt;
  std::string out;
  for (size_t i = at + 1; i < json.size(); ++i) {
    const char c = json[i];
    if (c == '"') return out;
    if (c != '\\' || i + 1 >= json.size()) {
      out += c;
      continue;
    }
    const char e = json[++i];
    switch (e) {
      case 'n': out += '\n'; break;
      case 't': out += '\t'; break;
      case 'r': out += '\r'; break;
      case 'b': out += '\b'; break;
      case 'f': out += '\f'; break;
      case 'u':
        if (i + 4 < json.size()) out += static_cast<char>(std::strtol(json.substr(i + 1, 4).c_str(), nullptr, 16));
        i += 4;
        break;
      default: out += e; break;  // \" \\ \/
    }
  }
  return std::nullopt;
}

// The exact float coordinates of a vertex, as written to PLY.
struct FloatPoint {
  float x, y, z;
  bool operator==(const FloatPoint& o) const { return x == o.x && y == o.y && z == o.z; }
};
struct FloatPointHash {
  size_t operator()(const FloatPoint& p) const {
    uint32_t b[3];
    std::memcpy(b, &p, sizeof(b));
    return (static_cast<size_t>(b[0]) * 73856093u) ^ (static_cast<size_t>(b[1]) * 19349663u) ^
           (static_cast<size_t>(b[2]) * 83492791u);
  }
};

FloatPoint ToFloat(const Eigen::Vector3d& p) {
  return {static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z())};
}

// ZoneFlags marks the faces of `mesh` with a vertex that `other` lacks.
std::vector<uint8_t> ZoneFlags(const Mesh& mesh, const Mesh& other) {
  std::unordered_set<FloatPoint, FloatPointHash> known;
  known.reserve(other.num_vertices());
  for (const Eigen::Vector3d& p : other.positions) known.insert(ToFloat(p));
  std::vector<uint8_t> new_vertex(mesh.num_vertices());
  for (size_t v = 0; v < mesh.num_vertices(); ++v) {
    new_vertex[v] = known.count(ToFloat(mesh.positions[v])) == 0 ? 1 : 0;
  }
  std::vector<uint8_t> flags(mesh.num_faces());
  for (size_t f = 0; f < mesh.num_faces(); ++f) {
    for (int k = 0; k < 3; ++k) flags[f] |= new_vertex[static_cast<size_t>(mesh.faces[f][k])];
  }
  return flags;
}

// FaceKey is a face's corner coordinates in a fixed (sorted) order, so the
// same triangle matches in both meshes whatever its vertex indices.
using FaceKey = std::array<FloatPoint, 3>;
struct FaceKeyHash {
  size_t operator()(const FaceKey& k) const {
    const FloatPointHash h;
    return h(k[0]) ^ (h(k[1]) * 31) ^ (h(k[2]) * 961);
  }
};

FaceKey KeyOf(const Mesh& mesh, size_t f) {
  FaceKey key;
  for (int k = 0; k < 3; ++k) key[k] = ToFloat(mesh.positions[static_cast<size_t>(mesh.faces[f][k])]);
  std::sort(key.begin(), key.end(), [](const FloatPoint& a, const FloatPoint& b) {
    return std::tie(a.x, a.y, a.z) < std::tie(b.x, b.y, b.z);
  });
  return key;
}

// SameFaces maps each face of `before` to the face of `after` with the same
// corners (-1 when the edit replaced it), so that the page can colour the
// source mesh outside the edit zone by the edited mesh's segmentation.
std::vector<int32_t> SameFaces(const Mesh& before, const Mesh& after) {
  std::unordered_map<FaceKey, int32_t, FaceKeyHash> index;
  index.reserve(after.num_faces());
  for (size_t f = 0; f < after.num_faces(); ++f) index.emplace(KeyOf(after, f), static_cast<int32_t>(f));
  std::vector<int32_t> map(before.num_faces(), -1);
  for (size_t f = 0; f < before.num_faces(); ++f) {
    const auto it = index.find(KeyOf(before, f));
    if (it != index.end()) map[f] = it->second;
  }
  return map;
}

template <typename T>
void Append(std::string* out, const T& value) {
  out->append(reinterpret_cast<const char*>(&value), sizeof(T));  // little-endian host
}

void AppendMesh(std::string* out, const Mesh& mesh) {
  for (const Eigen::Vector3d& p : mesh.positions) {
    for (int k = 0; k < 3; ++k) Append(out, static_cast<float>(p[k]));
  }
  for (const auto& f : mesh.faces) {
    for (int k = 0; k < 3; ++k) Append(out, static_cast<uint32_t>(f[k]));
  }
}

// ForScript makes text safe inside <script>...</script>: "</" never ends
// the element early ("<\/" means the same in JSON and JS strings).
std::string ForScript(const std::string& text) { return absl::StrReplaceAll(text, {{"</", "<\\/"}}); }

std::string HtmlEscape(const std::string& text) {
  return absl::StrReplaceAll(text, {{"&", "&amp;"}, {"<", "&lt;"}, {">", "&gt;"}, {"\"", "&quot;"}});
}

std::string JsonEscape(const std::string& text) {
  std::string out;
  for (const char c : text) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      out += ' ';
    } else {
      out += c;
    }
  }
  return out;
}

bool IsExecutable(const std::string& path) { return access(path.c_str(), X_OK) == 0; }

}  // namespace

absl::StatusOr<ViewInput> LoadViewInput(const std::string& dir, std::string* warning) {
  const fs::path folder(dir);
  ViewInput input;
  input.title = folder.filename().empty() ? folder.parent_path().filename().string()
                                          : folder.filename().string();
  const std::string json_path = (folder / "result.json").string();
  absl::StatusOr<std::string> json = ReadTextFile(json_path);
  if (!json.ok()) {
    return absl::NotFoundError(absl::StrCat(dir, " is not a blendseg result folder: ",
                                            json.status().message()));
  }
  input.result_json = *std::move(json);
  const std::string ply_path = (folder / "segmentation.ply").string();
  absl::StatusOr<Mesh> mesh = ReadMeshFile(ply_path);
  if (!mesh.ok()) {
    return absl::Status(mesh.status().code(),
                        absl::StrCat(ply_path, ": ", mesh.status().message()));
  }
  input.mesh = *std::move(mesh);

  const size_t edit = input.result_json.find("\"edit\":");
  if (edit == std::string::npos) return input;
  const std::optional<std::string> source = JsonStringAfter(input.result_json, "source", edit);
  if (!source) return input;
  for (const fs::path& candidate : {fs::path(*source), folder / *source}) {
    std::error_code ec;
    if (!fs::is_regular_file(candidate, ec)) continue;
    absl::StatusOr<Mesh> before = ReadMeshFile(candidate.string());
    if (before.ok()) {
      input.before = *std::move(before);
      return input;
    }
  }
  if (warning != nullptr) {
    *warning = absl::StrCat("the edit's source mesh ", *source,
                            " cannot be read; the page shows the edited mesh only");
  }
  return input;
}

std::string ThreeJsDir() {
  const char* dir = std::getenv("BLENDSEG_THREE_DIR");
  return dir != nullptr && *dir != '\0' ? dir : "/usr/share/javascript/three";
}

absl::StatusOr<std::string> BuildViewHtml(const ViewInput& input, const std::string& three_dir) {
  if (input.mesh.num_faces() == 0) return absl::InvalidArgumentError("the mesh has no faces");
  std::string three;
  for (const char* file : {"three.min.js", "examples/js/controls/OrbitControls.js"}) {
    const std::string path = (fs::path(three_dir) / file).string();
    absl::StatusOr<std::string> js = ReadTextFile(path);
    if (!js.ok()) {
      return absl::FailedPreconditionError(absl::StrCat(
          "three.js is missing (", path, "); install Debian's libjs-three "
          "(apt-get install libjs-three) or set BLENDSEG_THREE_DIR"));
    }
    absl::StrAppend(&three, ForScript(*js), "\n");
  }

  // The page decodes the mesh from one base64 string; browsers cap strings
  // at about 2^29 characters (V8), so keep well below.
  constexpr double kMaxBlobBytes = 256.0 * 1024 * 1024;
  const auto mesh_bytes = [](const Mesh& m) {
    return 12.0 * static_cast<double>(m.num_vertices() + m.num_faces()) + 5.0 * m.num_faces();
  };
  const double bytes = mesh_bytes(input.mesh) + (input.before ? mesh_bytes(*input.before) : 0);
  if (bytes > kMaxBlobBytes) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "the mesh is too large for a browser page: ", input.mesh.num_faces(), " faces need ",
        static_cast<int64_t>(bytes / (1024 * 1024)), " MiB of embedded data, at most ",
        static_cast<int64_t>(kMaxBlobBytes / (1024 * 1024)), " MiB (about 12M faces)"));
  }
  std::string blob;
  blob.reserve(12 * (input.mesh.num_vertices() + input.mesh.num_faces()));
  AppendMesh(&blob, input.mesh);
  std::vector<uint8_t> zone_after, zone_before;
  if (input.before) {
    AppendMesh(&blob, *input.before);
    for (const int32_t f : SameFaces(*input.before, input.mesh)) Append(&blob, f);
    zone_after = ZoneFlags(input.mesh, *input.before);
    zone_before = ZoneFlags(*input.before, input.mesh);
    blob.append(zone_after.begin(), zone_after.end());
    blob.append(zone_before.begin(), zone_before.end());
  }
  std::string meta = absl::StrCat("{\"title\": \"", JsonEscape(input.title), "\", \"mesh\": {",
                                  "\"vertices\": ", input.mesh.num_vertices(),
                                  ", \"faces\": ", input.mesh.num_faces(),
                                  ", \"zone\": ", input.before ? "true" : "false", "}");
  if (input.before) {
    absl::StrAppend(&meta, ", \"before\": {\"vertices\": ", input.before->num_vertices(),
                    ", \"faces\": ", input.before->num_faces(), ", \"zone\": true}");
  }
  meta += "}";

  // Replace the markers in order, each once, so no embedded text is
  // searched for markers.
  const std::string& page = ViewHtmlTemplate();
  const std::pair<std::string, std::string> parts[] = {
      {"@@TITLE@@", HtmlEscape(input.title)},
      {"@@THREE_JS@@", three},
      {"@@RESULT_JSON@@", ForScript(input.result_json)},
      {"@@MESH_META@@", ForScript(meta)},
      {"@@MESH_DATA@@", absl::Base64Escape(blob)},
      {"@@VIEW_JS@@", ForScript(ViewScript())}};
  std::string html;
  size_t at = 0;
  for (const auto& [marker, value] : parts) {
    const size_t found = page.find(marker, at);
    if (found == std::string::npos) return absl::InternalError(absl::StrCat("no ", marker));
    absl::StrAppend(&html, page.substr(at, found - at), value);
    at = found + marker.size();
  }
  html += page.substr(at);
  return html;
}

absl::StatusOr<std::string> WriteViewHtml(const std::string& dir, std::string* warning) {
  absl::StatusOr<ViewInput> input = LoadViewInput(dir, warning);
  if (!input.ok()) return input.status();
  absl::StatusOr<std::string> html = BuildViewHtml(*input, ThreeJsDir());
  if (!html.ok()) return html.status();
  const std::string path = (fs::path(dir) / "view.html").string();
  const std::string temp = path + ".tmp";
  {
    std::ofstream out(temp, std::ios::binary | std::ios::trunc);
    if (!out) {
      const int error = errno;
      const std::string message = absl::StrCat("cannot write ", temp, ": ", std::strerror(error));
      return error == EACCES || error == EROFS ? absl::PermissionDeniedError(message)
                                               : absl::InternalError(message);
    }
    out << *html;
    if (!out.flush()) return absl::InternalError(absl::StrCat("cannot write ", temp));
  }
  std::error_code ec;
  fs::rename(temp, path, ec);
  if (ec) return absl::InternalError(absl::StrCat("cannot rename ", temp, ": ", ec.message()));
  return path;
}

std::string FindHeadlessBrowser() {
  if (const char* env = std::getenv("BLENDSEG_BROWSER"); env != nullptr && *env != '\0') {
    return IsExecutable(env) ? env : "";
  }
  const char* path = std::getenv("PATH");
  const std::string dirs = path != nullptr ? path : "/usr/bin:/bin";
  for (const char* name : {"chromium-headless-shell", "chromium", "google-chrome"}) {
    std::istringstream in(dirs);
    for (std::string dir; std::getline(in, dir, ':');) {
      const std::string candidate = (fs::path(dir.empty() ? "." : dir) / name).string();
      if (IsExecutable(candidate)) return candidate;
    }
  }
  const std::string lib = "/usr/lib/chromium/chromium-headless-shell";
  return IsExecutable(lib) ? lib : "";
}

std::vector<std::string> HeadlessBrowserArgs(const std::string& url, const std::string& profile_dir,
                                             int width, int height) {
  return {"--headless",
          "--no-sandbox",  // runs as root in containers and CI
          "--use-angle=swiftshader",
          "--enable-unsafe-swiftshader",  // software WebGL, no GPU needed
          "--disable-background-networking",
          "--disable-component-update",
          "--disable-sync",
          "--disable-default-apps",
          "--no-first-run",
          "--hide-scrollbars",
          "--force-device-scale-factor=1",
          absl::StrCat("--user-data-dir=", profile_dir),
          absl::StrCat("--window-size=", width, ",", height),
          // The page draws synchronously after parsing; the budget lets the
          // browser run it (virtual time) before the shot.
          "--virtual-time-budget=30000",
          "--run-all-compositor-stages-before-draw",
          url};
}

absl::Status SnapshotPage(const std::string& html_path, const std::string& png_path,
                          const SnapshotOptions& options) {
  if (options.browser.empty()) {
    return absl::FailedPreconditionError(
        "no headless browser found: install Debian's chromium-headless-shell "
        "(apt-get install chromium-headless-shell) or set BLENDSEG_BROWSER");
  }
  std::error_code ec;
  const fs::path work = fs::temp_directory_path(ec) /
                        absl::StrCat("blendseg-view-", getpid(), "-",
                                     std::chrono::steady_clock::now().time_since_epoch().count());
  fs::create_directories(work / "profile", ec);
  if (ec) return absl::InternalError(absl::StrCat("cannot create ", work.string()));
  const fs::path shot = work / "shot.png";
  const fs::path log = work / "browser.log";
  std::string url = absl::StrCat("file://", fs::absolute(html_path).string());
  if (!options.hash.empty()) absl::StrAppend(&url, "#", options.hash);
  std::vector<std::string> args = {options.browser};
  const std::vector<std::string> rest =
      HeadlessBrowserArgs(url, (work / "profile").string(), options.width, options.height);
  args.insert(args.end(), rest.begin(), rest.end() - 1);
  args.push_back(absl::StrCat("--screenshot=", shot.string()));
  args.push_back(url);

  const pid_t pid = fork();
  if (pid < 0) return absl::InternalError(absl::StrCat("fork: ", std::strerror(errno)));
  if (pid == 0) {
    setpgid(0, 0);  // its own group, so that a timeout ends its helpers too
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
      dup2(fd, 1);
      dup2(fd, 2);
    }
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::milliseconds(static_cast<int64_t>(options.timeout_s * 1000));
  int status = 0;
  bool timed_out = false;
  while (waitpid(pid, &status, WNOHANG) == 0) {
    if (std::chrono::steady_clock::now() > deadline) {
      kill(-pid, SIGKILL);
      waitpid(pid, &status, 0);
      timed_out = true;
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  const bool exited_ok = !timed_out && WIFEXITED(status) && WEXITSTATUS(status) == 0;
  absl::Status result;
  if (exited_ok && fs::is_regular_file(shot, ec)) {
    fs::copy_file(shot, png_path, fs::copy_options::overwrite_existing, ec);
    if (ec) result = absl::InternalError(absl::StrCat("cannot write ", png_path, ": ", ec.message()));
  } else {
    std::string tail = ReadTextFile(log.string()).value_or("");
    if (tail.size() > 1500) tail = tail.substr(tail.size() - 1500);
    result = absl::InternalError(absl::StrCat(
        options.browser, timed_out ? " timed out" : " failed", " and wrote no screenshot of ",
        html_path, "; its output ends:\n", tail));
  }
  fs::remove_all(work, ec);
  return result;
}

}  // namespace blendseg::client
