// The dashboard (issue 13): a static single-page app that the REST gateway serves at "/" (and its
// assets under "/ui/"), from files embedded into the binary at build time (embed_assets.cmake;
// the list is in CMakeLists.txt), so that dolsimd serves it from any working directory and the
// page loads nothing from elsewhere. The page calls only the public REST API, same origin.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

namespace httplib {
struct Request;
struct Response;
}  // namespace httplib

namespace dolsim::rest {

struct EmbeddedAsset {
  const char* path;  // URL path, e.g. "/ui/app.js"
  const unsigned char* data;
  size_t size;
  const char* etag;  // quoted, from the content's SHA-256
};
// Generated (dashboard_assets.cc).
extern const EmbeddedAsset kEmbeddedAssets[];
extern const size_t kEmbeddedAssetCount;

// The asset served at url_path ("/" and "/index.html" are the page), or null.
const EmbeddedAsset* FindDashboardAsset(std::string_view url_path);

// Answers a GET or HEAD of a dashboard path: 200 with the asset, or 304 when If-None-Match names
// its ETag. Returns false (and leaves res alone) for any other method or path.
bool ServeDashboard(const httplib::Request& req, const std::string& path, httplib::Response& res);

}  // namespace dolsim::rest
