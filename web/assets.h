// The dashboard's files (the pages, their scripts and style, and the
// vendored uPlot of web/vendor/), compiled into the binary by
// web/CMakeLists.txt so that nothing is fetched or read at run time.
#ifndef CLPSWEEP_WEB_ASSETS_H_
#define CLPSWEEP_WEB_ASSETS_H_

#include <string_view>

namespace clpsweep::web {

struct Asset {
  std::string_view name;          // the file's name in web/ ("sweep.js", "uplot.min.css")
  std::string_view content_type;  // from its extension, with charset=utf-8
  std::string_view body;
};

// The file called `name`, or nullptr.
const Asset* FindAsset(std::string_view name);

}  // namespace clpsweep::web

#endif  // CLPSWEEP_WEB_ASSETS_H_
