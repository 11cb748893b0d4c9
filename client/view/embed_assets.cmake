# embed_assets.cmake: writes OUT, a .cc that defines ViewHtmlTemplate() and
# ViewScript() from HTML and JS (run with cmake -P at build time, so that
# editing a file re-embeds it).
file(READ "${HTML}" html)
file(READ "${JS}" js)
foreach(text IN ITEMS "${html}" "${js}")
  string(FIND "${text}" ")blendseg_asset\"" clash)
  if(NOT clash EQUAL -1)
    message(FATAL_ERROR "an embedded view file contains the raw-string delimiter")
  endif()
endforeach()
file(WRITE "${OUT}.tmp" "// Generated from client/view/ by embed_assets.cmake; do not edit.
#include \"view_assets.h\"
namespace blendseg::client {
const std::string& ViewHtmlTemplate() {
  static const std::string* text = new std::string(R\"blendseg_asset(${html})blendseg_asset\");
  return *text;
}
const std::string& ViewScript() {
  static const std::string* text = new std::string(R\"blendseg_asset(${js})blendseg_asset\");
  return *text;
}
}  // namespace blendseg::client
")
file(COPY_FILE "${OUT}.tmp" "${OUT}" ONLY_IF_DIFFERENT)
file(REMOVE "${OUT}.tmp")
