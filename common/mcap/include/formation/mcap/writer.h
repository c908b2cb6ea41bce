#pragma once
// An MCAP writer (https://mcap.dev/spec, major version 0): the container
// Foxglove, the mcap CLI and rosbag2 read. Messages go into chunks (zstd or
// uncompressed) with a Message Index per channel after each chunk; the summary
// holds every Schema and Channel, the Chunk Indexes, Metadata Indexes and the
// Statistics, with a Summary Offset per group, so a reader seeks from the
// footer. Pure serialization: bytes to an ostream, no clock, no printing.
//
// Written here rather than taken from foxglove/mcap's C++ headers: no Debian
// package has them, and the format is a short list of little-endian records.
// tests/view/mcap_check.js reads the output with @mcap/core's indexed reader.

#include <cstdint>
#include <map>
#include <optional>
#include <ostream>
#include <string>
#include <string_view>
#include <vector>

namespace formation::mcap {

enum class Compression { kNone, kZstd };

struct WriterOptions {
  std::string profile;                ///< the Header's profile ("" : none of the well-known ones)
  std::string library = "formation";  ///< the Header's library
  Compression compression = Compression::kZstd;
  int zstd_level = 3;                ///< [1, 19]
  std::size_t chunk_size = 1 << 20;  ///< [bytes, uncompressed] a chunk is closed past this
  std::optional<std::string> validate() const;
};

/// What close() wrote.
struct Statistics {
  std::uint64_t messages = 0;
  std::uint32_t chunks = 0;
  std::uint64_t bytes = 0;  ///< the file's size
  std::map<std::uint16_t, std::uint64_t> per_channel;
};

class Writer {
 public:
  /// Writes the magic and the Header. `out` must outlive the writer and be
  /// opened in binary mode. Throws std::invalid_argument on bad options.
  Writer(std::ostream& out, WriterOptions options = {});
  ~Writer();
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  /// A schema (e.g. encoding "protobuf", data a FileDescriptorSet); returns its id (>= 1).
  std::uint16_t add_schema(const std::string& name, const std::string& encoding, std::string_view data);
  /// A channel of messages on `topic` (schema_id 0: none); returns its id (>= 1).
  std::uint16_t add_channel(std::uint16_t schema_id, const std::string& topic, const std::string& message_encoding,
                            const std::map<std::string, std::string>& metadata = {});
  /// A Metadata record (e.g. the run's scenario and id), indexed in the summary.
  void add_metadata(const std::string& name, const std::map<std::string, std::string>& metadata);
  /// A message on `channel` (from add_channel), times in ns since the Unix epoch.
  void write(std::uint16_t channel, std::uint32_t sequence, std::uint64_t log_time, std::uint64_t publish_time,
             std::string_view data);
  /// Closes the last chunk and writes the summary, the footer and the magic.
  /// Throws std::runtime_error if the stream failed. Called once; later calls return the same.
  Statistics close();

 private:
  struct Impl;
  Impl* impl_;
};

/// CRC-32 (ISO-HDLC, as zlib's crc32) of bytes, continuing from crc.
std::uint32_t crc32(std::string_view bytes, std::uint32_t crc = 0);

}  // namespace formation::mcap
