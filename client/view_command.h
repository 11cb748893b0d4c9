// view_command.h: `blendseg view DIR`: writes DIR/view.html, one
// self-contained page (three.js, the page script, result.json and the mesh
// embedded) that shows a segment or edit result in a browser opened from
// disk, and optionally a PNG snapshot of it through a headless Chromium.
#ifndef BLENDSEG_CLIENT_VIEW_COMMAND_H_
#define BLENDSEG_CLIENT_VIEW_COMMAND_H_

#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "mesh/mesh.h"

namespace blendseg::client {

// ViewInput is what the page shows.
struct ViewInput {
  std::string title;        // shown in the page's title (the folder name)
  std::string result_json;  // the text of result.json (face_patch in `mesh`'s face order)
  Mesh mesh;                // the segmented mesh (segmentation.ply)
  // For an edit result: the source mesh, when it can be read. The edit zone
  // is derived from it: faces of either mesh with a vertex the other one
  // does not have (the edit keeps the other vertices bit for bit); source
  // faces that the edited mesh still has are shown with their patch.
  std::optional<Mesh> before;
};

// LoadViewInput reads result folder `dir`: result.json and segmentation.ply,
// and for an edit (result.json has "edit") the source mesh named by
// edit.source (as given, else relative to `dir`); a missing source is not
// an error (the page then has no before/after), `warning` (may be null)
// says so. Errors: NOT_FOUND / INVALID_ARGUMENT (with the path) when
// result.json or segmentation.ply is missing or malformed.
absl::StatusOr<ViewInput> LoadViewInput(const std::string& dir, std::string* warning);

// ThreeJsDir is where the page's three.js comes from: $BLENDSEG_THREE_DIR,
// else /usr/share/javascript/three (Debian's libjs-three).
std::string ThreeJsDir();

// BuildViewHtml is the page for `input`, with three.min.js and
// examples/js/controls/OrbitControls.js of `three_dir` embedded.
// Errors: FAILED_PRECONDITION naming the package when three.js is missing;
// INVALID_ARGUMENT when the mesh is empty; RESOURCE_EXHAUSTED when the
// embedded mesh data would exceed 256 MiB (about 12M faces), more than a
// browser decodes from one string.
absl::StatusOr<std::string> BuildViewHtml(const ViewInput& input, const std::string& three_dir);

// WriteViewHtml loads `dir` (LoadViewInput), builds the page and writes
// dir/view.html; returns its path. Errors: those of LoadViewInput and
// BuildViewHtml; PERMISSION_DENIED / INTERNAL when the file cannot be written.
absl::StatusOr<std::string> WriteViewHtml(const std::string& dir, std::string* warning);

// FindHeadlessBrowser is the headless Chromium to run: $BLENDSEG_BROWSER,
// else chromium-headless-shell, chromium or google-chrome from $PATH (or
// /usr/lib/chromium/chromium-headless-shell); empty when there is none.
std::string FindHeadlessBrowser();

// SnapshotOptions say how to take a PNG of a page.
struct SnapshotOptions {
  std::string browser;  // from FindHeadlessBrowser
  int width = 1200;
  int height = 800;
  std::string hash;      // URL fragment without '#', e.g. "state=before"
  double timeout_s = 120;
};

// HeadlessBrowserArgs are the command-line arguments (after the program) to
// load `url` in headless Chromium with software WebGL and no network
// traffic of its own, in a fresh profile `profile_dir`.
std::vector<std::string> HeadlessBrowserArgs(const std::string& url, const std::string& profile_dir,
                                             int width, int height);

// SnapshotPage renders `html_path` in the headless browser and writes the
// screenshot to `png_path`. Errors: FAILED_PRECONDITION when no browser is
// given (naming the package to install); INTERNAL with the tail of the
// browser's output when it fails, times out or writes no PNG.
absl::Status SnapshotPage(const std::string& html_path, const std::string& png_path,
                          const SnapshotOptions& options);

}  // namespace blendseg::client

#endif  // BLENDSEG_CLIENT_VIEW_COMMAND_H_
