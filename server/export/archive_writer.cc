#include "dolsim/export/archive_writer.h"

#include <archive.h>
#include <archive_entry.h>

#include <ctime>
#include <memory>
#include <utility>

namespace dolsim::exports {
namespace {

constexpr size_t kCopyBlock = 64 * 1024;

la_ssize_t WriteCallback(struct archive*, void* client, const void* buffer, size_t length) {
  auto* write = static_cast<ArchiveWriter::ByteSink*>(client);
  return (*write)(static_cast<const char*>(buffer), length) ? static_cast<la_ssize_t>(length) : -1;
}

}  // namespace

ArchiveWriter::ArchiveWriter(ArchiveFormat format, std::string directory, ByteSink write)
    : format_(format), directory_(std::move(directory)), write_(std::move(write)) {
  archive_ = archive_write_new();
  int r = format_ == ArchiveFormat::kZip ? archive_write_set_format_zip(archive_)
                                         : archive_write_set_format_pax_restricted(archive_);
  if (r == ARCHIVE_OK && format_ == ArchiveFormat::kZip) {
    r = archive_write_zip_set_compression_deflate(archive_);
  }
  // Blocks of 10 KiB (libarchive's default) go to the callback as they fill; no padding of the
  // last block beyond the format's own.
  if (r == ARCHIVE_OK) r = archive_write_set_bytes_in_last_block(archive_, 1);
  if (r == ARCHIVE_OK) r = archive_write_open(archive_, &write_, nullptr, WriteCallback, nullptr);
  if (r != ARCHIVE_OK) Fail("cannot start the archive");
}

ArchiveWriter::~ArchiveWriter() {
  if (spool_ != nullptr) std::fclose(spool_);
  if (archive_ != nullptr) {
    // An unfinished archive (a failed export) is abandoned, not completed: the client sees a
    // cut-off body rather than a valid archive missing files.
    if (!finished_) archive_write_fail(archive_);
    archive_write_free(archive_);
  }
}

bool ArchiveWriter::Fail(const std::string& what) {
  if (error_.empty()) {
    const char* detail = archive_ != nullptr ? archive_error_string(archive_) : nullptr;
    error_ = detail != nullptr ? what + ": " + detail : what;
  }
  return false;
}

bool ArchiveWriter::WriteHeader(int64_t size) {
  std::unique_ptr<struct archive_entry, void (*)(struct archive_entry*)> entry(
      archive_entry_new(), archive_entry_free);
  archive_entry_set_pathname(entry.get(), (directory_ + "/" + name_).c_str());
  archive_entry_set_filetype(entry.get(), AE_IFREG);
  archive_entry_set_perm(entry.get(), 0644);
  archive_entry_set_mtime(entry.get(), std::time(nullptr), 0);
  if (size >= 0) archive_entry_set_size(entry.get(), size);
  if (archive_write_header(archive_, entry.get()) != ARCHIVE_OK) {
    return Fail("cannot write the header of " + name_);
  }
  return true;
}

bool ArchiveWriter::Open(const std::string& name) {
  if (!error_.empty()) return false;
  name_ = name;
  if (format_ == ArchiveFormat::kZip) return WriteHeader(-1);
  spool_ = std::tmpfile();
  spooled_ = 0;
  if (spool_ == nullptr) return Fail("cannot create a temporary file for " + name);
  return true;
}

bool ArchiveWriter::Write(std::string_view data) {
  if (!error_.empty()) return false;
  if (data.empty()) return true;
  if (spool_ != nullptr) {
    if (std::fwrite(data.data(), 1, data.size(), spool_) != data.size()) {
      return Fail("cannot write the temporary file of " + name_);
    }
    spooled_ += static_cast<int64_t>(data.size());
    return true;
  }
  if (archive_write_data(archive_, data.data(), data.size()) < 0) {
    return Fail("cannot write " + name_);
  }
  return true;
}

bool ArchiveWriter::Close() {
  if (!error_.empty()) return false;
  if (spool_ != nullptr) {
    std::FILE* spool = std::exchange(spool_, nullptr);
    bool ok = std::fflush(spool) == 0 && std::fseek(spool, 0, SEEK_SET) == 0;
    if (!ok) {
      std::fclose(spool);
      return Fail("cannot read back the temporary file of " + name_);
    }
    ok = WriteHeader(spooled_);
    std::unique_ptr<char[]> block(new char[kCopyBlock]);
    for (size_t n; ok && (n = std::fread(block.get(), 1, kCopyBlock, spool)) > 0;) {
      if (archive_write_data(archive_, block.get(), n) < 0) ok = Fail("cannot write " + name_);
    }
    if (ok && std::ferror(spool)) ok = Fail("cannot read back the temporary file of " + name_);
    std::fclose(spool);
    if (!ok) return false;
  }
  if (archive_write_finish_entry(archive_) != ARCHIVE_OK) return Fail("cannot finish " + name_);
  return true;
}

bool ArchiveWriter::Finish() {
  if (!error_.empty()) return false;
  if (archive_write_close(archive_) != ARCHIVE_OK) return Fail("cannot finish the archive");
  finished_ = true;
  return true;
}

}  // namespace dolsim::exports
