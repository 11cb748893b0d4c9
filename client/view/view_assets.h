// view_assets.h: the viewer page's template and script (client/view/
// view.html and view.js), embedded at build time by client/CMakeLists.txt.
#ifndef BLENDSEG_CLIENT_VIEW_VIEW_ASSETS_H_
#define BLENDSEG_CLIENT_VIEW_VIEW_ASSETS_H_

#include <string>

namespace blendseg::client {

// ViewHtmlTemplate is view.html with its @@...@@ markers.
const std::string& ViewHtmlTemplate();

// ViewScript is view.js.
const std::string& ViewScript();

}  // namespace blendseg::client

#endif  // BLENDSEG_CLIENT_VIEW_VIEW_ASSETS_H_
