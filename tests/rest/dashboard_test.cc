// The dashboard's static files (server/rest/static_assets.h): served from the binary at "/" and
// "/ui/", revalidated by ETag, behind the same Host check as the API. The gateway's channel
// points nowhere: serving the page calls no gRPC method.
#include <gmock/gmock.h>
#include <grpcpp/create_channel.h>
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>

#include "dolsim/rest/rest_gateway.h"
#include "raw_http_client.h"

namespace dolsim::rest {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;
using test_http::Fetch;
using test_http::HttpRequest;

class DashboardTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto gw = RestGateway::Start(
        grpc::CreateChannel("127.0.0.1:1", grpc::InsecureChannelCredentials()), "127.0.0.1:0");
    ASSERT_TRUE(gw.ok()) << gw.status();
    gateway_ = *std::move(gw);
  }
  std::optional<test_http::HttpResponse> Get(const std::string& target,
                                             std::vector<std::pair<std::string, std::string>> headers = {},
                                             const std::string& method = "GET") {
    HttpRequest r{method, target, "", ""};
    r.headers = std::move(headers);
    return Fetch(gateway_->port(), r);
  }
  std::unique_ptr<RestGateway> gateway_;
};

TEST_F(DashboardTest, ThePageIsServedAtTheRootWithItsPolicy) {
  for (const char* target : {"/", "/index.html"}) {
    const auto r = Get(target);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200) << target;
    EXPECT_EQ(r->Header("content-type"), "text/html; charset=utf-8");
    EXPECT_THAT(r->body, StartsWith("<!doctype html>"));
    EXPECT_THAT(r->body, HasSubstr("<script src=\"/ui/app.js\""));
    // Nothing from elsewhere: scripts, styles and connections from this origin only.
    EXPECT_THAT(r->Header("content-security-policy"), HasSubstr("default-src 'none'"));
    EXPECT_THAT(r->Header("content-security-policy"), HasSubstr("connect-src 'self'"));
    EXPECT_EQ(r->Header("x-content-type-options"), "nosniff");
  }
}

TEST_F(DashboardTest, AssetsComeFromTheBinaryWhateverTheWorkingDirectory) {
  const auto chart = Get("/ui/chart.min.js");
  ASSERT_TRUE(chart);
  EXPECT_EQ(chart->status, 200);
  EXPECT_EQ(chart->Header("content-type"), "text/javascript; charset=utf-8");
  // Debian's libjs-chart.js, byte for byte.
  std::ifstream f("/usr/share/javascript/chart.js/chart.min.js", std::ios::binary);
  ASSERT_TRUE(f) << "libjs-chart.js is not installed";
  std::stringstream want;
  want << f.rdbuf();
  EXPECT_EQ(chart->body, want.str());
  for (const char* target : {"/ui/app.js", "/ui/charts.js"}) {
    const auto r = Get(target);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200) << target;
    EXPECT_EQ(r->Header("content-type"), "text/javascript; charset=utf-8");
    EXPECT_THAT(r->body, HasSubstr("'use strict';"));
  }
  const auto css = Get("/ui/app.css");
  ASSERT_TRUE(css);
  EXPECT_EQ(css->Header("content-type"), "text/css; charset=utf-8");
}

TEST_F(DashboardTest, ETagRevalidationAnswers304) {
  const auto first = Get("/ui/app.js");
  ASSERT_TRUE(first);
  const std::string etag = first->Header("etag");
  EXPECT_THAT(etag, StartsWith("\""));
  EXPECT_EQ(first->Header("cache-control"), "no-cache");
  const auto again = Get("/ui/app.js", {{"If-None-Match", "\"other\", " + etag}});
  ASSERT_TRUE(again);
  EXPECT_EQ(again->status, 304);
  EXPECT_EQ(again->body, "");
  const auto changed = Get("/ui/app.js", {{"If-None-Match", "\"other\""}});
  ASSERT_TRUE(changed);
  EXPECT_EQ(changed->status, 200);
  EXPECT_EQ(changed->body, first->body);
  // Each file its own tag.
  EXPECT_NE(Get("/ui/charts.js")->Header("etag"), etag);
}

TEST_F(DashboardTest, OtherPathsAndMethodsAreTheApisAnswers) {
  const auto missing = Get("/ui/nothing.js");
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->status, 404);
  EXPECT_EQ(missing->Header("content-type"), "application/json");
  HttpRequest post{"POST", "/", "{}", "application/json"};
  const auto r = Fetch(gateway_->port(), post);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);
  EXPECT_THAT(r->body, HasSubstr("no route for POST /"));
}

TEST_F(DashboardTest, TheHostCheckAppliesToThePage) {
  HttpRequest r{"GET", "/", "", ""};
  r.host = "evil.example";  // DNS rebinding
  const auto refused = Fetch(gateway_->port(), r);
  ASSERT_TRUE(refused);
  EXPECT_EQ(refused->status, 403);
  EXPECT_THAT(refused->body, HasSubstr("evil.example"));
  r.host = "localhost:8080";
  EXPECT_EQ(Fetch(gateway_->port(), r)->status, 200);
}

}  // namespace
}  // namespace dolsim::rest
