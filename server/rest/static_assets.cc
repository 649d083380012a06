#include "static_assets.h"

#include <httplib.h>


namespace dolsim::rest {
namespace {

std::string_view ContentType(std::string_view path) {
  if (path.ends_with(".html")) return "text/html; charset=utf-8";
  if (path.ends_with(".js")) return "text/javascript; charset=utf-8";
  if (path.ends_with(".css")) return "text/css; charset=utf-8";
  if (path.ends_with(".svg")) return "image/svg+xml";
  if (path.ends_with(".png")) return "image/png";
  return "application/octet-stream";
}

// If-None-Match: "a", "b" or *.
bool Matches(std::string_view if_none_match, std::string_view etag) {
  while (!if_none_match.empty()) {
    const size_t comma = if_none_match.find(',');
    std::string_view tag = if_none_match.substr(0, comma);
    if_none_match = comma == std::string_view::npos ? "" : if_none_match.substr(comma + 1);
    while (!tag.empty() && (tag.front() == ' ' || tag.front() == '\t')) tag.remove_prefix(1);
    while (!tag.empty() && (tag.back() == ' ' || tag.back() == '\t')) tag.remove_suffix(1);
    if (tag.starts_with("W/")) tag.remove_prefix(2);
    if (tag == "*" || tag == etag) return true;
  }
  return false;
}

}  // namespace

const EmbeddedAsset* FindDashboardAsset(std::string_view url_path) {
  if (url_path == "/") url_path = "/index.html";
  for (size_t i = 0; i < kEmbeddedAssetCount; ++i) {
    if (url_path == kEmbeddedAssets[i].path) return &kEmbeddedAssets[i];
  }
  return nullptr;
}

bool ServeDashboard(const httplib::Request& req, const std::string& path, httplib::Response& res) {
  if (req.method != "GET" && req.method != "HEAD") return false;
  const EmbeddedAsset* asset = FindDashboardAsset(path);
  if (asset == nullptr) return false;
  // Revalidated on every load (cheap: 304), so that a new dolsimd's page is never stale.
  res.set_header("Cache-Control", "no-cache");
  res.set_header("ETag", asset->etag);
  res.set_header("X-Content-Type-Options", "nosniff");
  const std::string_view type = ContentType(asset->path);
  if (type.starts_with("text/html")) {
    // Everything from this origin only: nothing is fetched from elsewhere, no inline script.
    res.set_header("Content-Security-Policy",
                   "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
                   "connect-src 'self'; form-action 'none'; base-uri 'none'; frame-ancestors 'none'");
    res.set_header("Referrer-Policy", "no-referrer");
  }
  if (req.has_header("If-None-Match") && Matches(req.get_header_value("If-None-Match"), asset->etag)) {
    res.status = 304;
    return true;
  }
  res.status = 200;
  res.set_content(reinterpret_cast<const char*>(asset->data), asset->size, std::string(type).c_str());
  return true;
}

}  // namespace dolsim::rest
