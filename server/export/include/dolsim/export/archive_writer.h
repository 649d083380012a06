// A FileSink that writes a zip or a tar archive through libarchive to a byte callback (the HTTP
// response of REST `GET /v1/experiments/{id}:export`), with every file under one directory.
// zip: each file is deflated and streamed as it is written (sizes in data descriptors, zip64).
// tar (POSIX pax): a header carries its file's size, so each file is first spooled to an
// unlinked temporary file (tmpfile(3), in $TMPDIR or /tmp), then copied out: memory stays
// bounded, the disk holds the largest file for a while.
#pragma once

#include <cstdio>
#include <functional>
#include <string>
#include <string_view>

#include "dolsim/export/experiment_export.h"

struct archive;

namespace dolsim::exports {

enum class ArchiveFormat { kZip, kTar };

class ArchiveWriter : public FileSink {
 public:
  // `write` takes the archive's bytes in order; false stops the archive (the client went away).
  using ByteSink = std::function<bool(const char* data, size_t size)>;
  ArchiveWriter(ArchiveFormat format, std::string directory, ByteSink write);
  ~ArchiveWriter() override;
  ArchiveWriter(const ArchiveWriter&) = delete;
  ArchiveWriter& operator=(const ArchiveWriter&) = delete;

  bool Open(const std::string& name) override;
  bool Write(std::string_view data) override;
  bool Close() override;
  // Writes the archive's end (zip: the central directory). After the last Close().
  bool Finish();
  std::string error() const override { return error_; }

 private:
  bool Fail(const std::string& what);
  bool WriteHeader(int64_t size);  // size < 0: unknown (zip only)

  ArchiveFormat format_;
  std::string directory_;
  ByteSink write_;
  struct archive* archive_ = nullptr;
  std::string name_;              // the open file
  std::FILE* spool_ = nullptr;    // tar: the open file's bytes
  int64_t spooled_ = 0;
  std::string error_;
  bool finished_ = false;
};

}  // namespace dolsim::exports
