#include "formation/mcap/writer.h"

#include <zlib.h>
#include <zstd.h>

#include <algorithm>
#include <cassert>
#include <limits>
#include <stdexcept>

namespace formation::mcap {
namespace {

enum Op : std::uint8_t {
  kHeader = 0x01,
  kFooter = 0x02,
  kSchema = 0x03,
  kChannel = 0x04,
  kMessage = 0x05,
  kChunk = 0x06,
  kMessageIndex = 0x07,
  kChunkIndex = 0x08,
  kStatistics = 0x0B,
  kMetadata = 0x0C,
  kMetadataIndex = 0x0D,
  kSummaryOffset = 0x0E,
  kDataEnd = 0x0F,
};

constexpr char kMagic[] = {'\x89', 'M', 'C', 'A', 'P', '0', '\r', '\n'};

/// Little-endian serialization into a byte string (the spec's types).
class Bytes {
 public:
  Bytes& u8(std::uint8_t v) {
    s_.push_back(static_cast<char>(v));
    return *this;
  }
  Bytes& u16(std::uint16_t v) { return le(v, 2); }
  Bytes& u32(std::uint32_t v) { return le(v, 4); }
  Bytes& u64(std::uint64_t v) { return le(v, 8); }
  Bytes& raw(std::string_view b) {
    s_.append(b.data(), b.size());
    return *this;
  }
  Bytes& str(std::string_view b) {
    if (b.size() > std::numeric_limits<std::uint32_t>::max()) throw std::length_error("mcap: string longer than 4 GiB");
    return u32(static_cast<std::uint32_t>(b.size())).raw(b);
  }
  Bytes& map(const std::map<std::string, std::string>& m) {
    Bytes body;
    for (const auto& [k, v] : m) body.str(k).str(v);
    return str(body.s_);
  }
  /// <op><u64 length><content>
  Bytes& record(std::uint8_t op, const Bytes& content) {
    u8(op).u64(content.s_.size());
    return raw(content.s_);
  }
  const std::string& str() const { return s_; }
  std::size_t size() const { return s_.size(); }
  void clear() { s_.clear(); }

 private:
  Bytes& le(std::uint64_t v, int n) {
    for (int i = 0; i < n; ++i) s_.push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
    return *this;
  }
  std::string s_;
};

struct ChunkIndex {
  std::uint64_t start_time, end_time, offset, length, index_length, compressed_size, uncompressed_size;
  std::map<std::uint16_t, std::uint64_t> index_offsets;
};

}  // namespace

std::uint32_t crc32(std::string_view bytes, std::uint32_t crc) {
  // zlib's crc32 takes uInt lengths: feed it in pieces for the rare > 4 GiB case.
  while (!bytes.empty()) {
    const std::size_t n = std::min<std::size_t>(bytes.size(), 1u << 30);
    crc = static_cast<std::uint32_t>(::crc32(crc, reinterpret_cast<const Bytef*>(bytes.data()), static_cast<uInt>(n)));
    bytes.remove_prefix(n);
  }
  return crc;
}

std::optional<std::string> WriterOptions::validate() const {
  if (zstd_level < 1 || zstd_level > 19)
    return "zstd_level must be in [1, 19] (got " + std::to_string(zstd_level) + ")";
  if (chunk_size < 1024) return "chunk_size must be >= 1 KiB";
  return std::nullopt;
}

struct Writer::Impl {
  std::ostream& out;
  WriterOptions options;
  std::uint64_t position = 0;  ///< bytes written so far
  bool closed = false;
  Statistics stats;

  Bytes schemas, channels;  ///< their records, kept for the summary
  std::uint16_t schema_count = 0, channel_count = 0;
  std::vector<std::pair<std::uint64_t, std::uint64_t>> metadata_offsets;  ///< offset, length
  std::vector<std::string> metadata_names;
  std::uint64_t first_time = std::numeric_limits<std::uint64_t>::max(), last_time = 0;

  // The open chunk.
  Bytes chunk;
  std::uint64_t chunk_start = std::numeric_limits<std::uint64_t>::max(), chunk_end = 0;
  std::map<std::uint16_t, std::vector<std::pair<std::uint64_t, std::uint64_t>>> chunk_index;  ///< log_time, offset
  std::vector<ChunkIndex> chunk_indexes;

  Impl(std::ostream& o, WriterOptions opt) : out(o), options(std::move(opt)) {}

  void emit(const std::string& bytes) {
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    position += bytes.size();
  }

  void flush_chunk() {
    if (chunk.size() == 0) return;
    std::string compressed;
    const char* compression = "";
    if (options.compression == Compression::kZstd) {
      compressed.resize(ZSTD_compressBound(chunk.size()));
      const std::size_t n =
          ZSTD_compress(compressed.data(), compressed.size(), chunk.str().data(), chunk.size(), options.zstd_level);
      if (ZSTD_isError(n)) throw std::runtime_error(std::string("mcap: zstd: ") + ZSTD_getErrorName(n));
      compressed.resize(n);
      compression = "zstd";
    }
    const std::string& records = options.compression == Compression::kZstd ? compressed : chunk.str();
    Bytes body;
    body.u64(chunk_start).u64(chunk_end).u64(chunk.size()).u32(crc32(chunk.str())).str(compression);
    body.u64(records.size()).raw(records);
    Bytes rec;
    rec.record(kChunk, body);
    ChunkIndex ci{chunk_start, chunk_end, position, rec.size(), 0, records.size(), chunk.size(), {}};
    emit(rec.str());
    Bytes indexes;
    for (auto& [channel, entries] : chunk_index) {
      // Sorted by log time (stable in file order): readers binary-search it.
      std::stable_sort(entries.begin(), entries.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
      Bytes arr, mi;
      for (const auto& [t, off] : entries) arr.u64(t).u64(off);
      mi.u16(channel).str(arr.str());
      ci.index_offsets[channel] = position + indexes.size();
      indexes.record(kMessageIndex, mi);
    }
    ci.index_length = indexes.size();
    emit(indexes.str());
    chunk_indexes.push_back(std::move(ci));
    ++stats.chunks;
    chunk.clear();
    chunk_index.clear();
    chunk_start = std::numeric_limits<std::uint64_t>::max();
    chunk_end = 0;
  }
};

Writer::Writer(std::ostream& out, WriterOptions options) {
  if (auto err = options.validate()) throw std::invalid_argument("mcap writer: " + *err);
  impl_ = new Impl(out, std::move(options));
  Bytes b, h;
  h.str(impl_->options.profile).str(impl_->options.library);
  b.raw(std::string_view(kMagic, sizeof kMagic)).record(kHeader, h);
  impl_->emit(b.str());
}

Writer::~Writer() { delete impl_; }

std::uint16_t Writer::add_schema(const std::string& name, const std::string& encoding, std::string_view data) {
  assert(!impl_->closed);
  if (impl_->schema_count == std::numeric_limits<std::uint16_t>::max()) throw std::length_error("mcap: 65535 schemas");
  const std::uint16_t id = ++impl_->schema_count;
  Bytes body, rec;
  body.u16(id).str(name).str(encoding).str(data);
  rec.record(kSchema, body);
  impl_->schemas.raw(rec.str());
  impl_->emit(rec.str());  // in the data section, before any chunk that uses it
  return id;
}

std::uint16_t Writer::add_channel(std::uint16_t schema_id, const std::string& topic,
                                  const std::string& message_encoding,
                                  const std::map<std::string, std::string>& metadata) {
  assert(!impl_->closed);
  assert(schema_id <= impl_->schema_count);
  if (impl_->channel_count == std::numeric_limits<std::uint16_t>::max())
    throw std::length_error("mcap: 65535 channels");
  const std::uint16_t id = ++impl_->channel_count;  // from 1, as schemas
  Bytes body, rec;
  body.u16(id).u16(schema_id).str(topic).str(message_encoding).map(metadata);
  rec.record(kChannel, body);
  impl_->channels.raw(rec.str());
  impl_->emit(rec.str());
  return id;
}

void Writer::add_metadata(const std::string& name, const std::map<std::string, std::string>& metadata) {
  assert(!impl_->closed);
  impl_->flush_chunk();  // metadata records may not be inside a chunk
  Bytes body, rec;
  body.str(name).map(metadata);
  rec.record(kMetadata, body);
  impl_->metadata_offsets.emplace_back(impl_->position, rec.size());
  impl_->metadata_names.push_back(name);
  impl_->emit(rec.str());
}

void Writer::write(std::uint16_t channel, std::uint32_t sequence, std::uint64_t log_time, std::uint64_t publish_time,
                   std::string_view data) {
  Impl& w = *impl_;
  assert(!w.closed);
  assert(channel >= 1 && channel <= w.channel_count);
  Bytes body;
  body.u16(channel).u32(sequence).u64(log_time).u64(publish_time).raw(data);
  w.chunk_index[channel].emplace_back(log_time, w.chunk.size());
  w.chunk.record(kMessage, body);
  w.chunk_start = std::min(w.chunk_start, log_time);
  w.chunk_end = std::max(w.chunk_end, log_time);
  w.first_time = std::min(w.first_time, log_time);
  w.last_time = std::max(w.last_time, log_time);
  ++w.stats.messages;
  ++w.stats.per_channel[channel];
  if (w.chunk.size() >= w.options.chunk_size) w.flush_chunk();
}

Statistics Writer::close() {
  Impl& w = *impl_;
  if (w.closed) return w.stats;
  w.closed = true;
  w.flush_chunk();
  {
    Bytes body, rec;
    body.u32(0);  // the data section's CRC: not computed (as the reference C++ writer)
    rec.record(kDataEnd, body);
    w.emit(rec.str());
  }
  // The summary, grouped by opcode, and a Summary Offset for each group.
  const std::uint64_t summary_start = w.position;
  Bytes summary, offsets;
  auto group = [&](std::uint8_t op, const std::string& records) {
    if (records.empty()) return;
    Bytes so;
    so.u8(op).u64(summary_start + summary.size()).u64(records.size());
    offsets.record(kSummaryOffset, so);
    summary.raw(records);
  };
  group(kSchema, w.schemas.str());
  group(kChannel, w.channels.str());
  {
    Bytes stats, counts;
    for (const auto& [ch, n] : w.stats.per_channel) counts.u16(ch).u64(n);
    const bool any = w.stats.messages > 0;
    stats.u64(w.stats.messages)
        .u16(w.schema_count)
        .u32(w.channel_count)
        .u32(0)
        .u32(static_cast<std::uint32_t>(w.metadata_offsets.size()))
        .u32(w.stats.chunks)
        .u64(any ? w.first_time : 0)
        .u64(any ? w.last_time : 0)
        .str(counts.str());
    Bytes rec;
    rec.record(kStatistics, stats);
    group(kStatistics, rec.str());
  }
  {
    Bytes recs;
    for (std::size_t i = 0; i < w.metadata_offsets.size(); ++i) {
      Bytes body;
      body.u64(w.metadata_offsets[i].first).u64(w.metadata_offsets[i].second).str(w.metadata_names[i]);
      recs.record(kMetadataIndex, body);
    }
    group(kMetadataIndex, recs.str());
  }
  {
    Bytes recs;
    for (const ChunkIndex& c : w.chunk_indexes) {
      Bytes offs, body;
      for (const auto& [ch, off] : c.index_offsets) offs.u16(ch).u64(off);
      body.u64(c.start_time).u64(c.end_time).u64(c.offset).u64(c.length).str(offs.str()).u64(c.index_length);
      body.str(w.options.compression == Compression::kZstd ? "zstd" : "")
          .u64(c.compressed_size)
          .u64(c.uncompressed_size);
      recs.record(kChunkIndex, body);
    }
    group(kChunkIndex, recs.str());
  }
  const std::uint64_t summary_offset_start = summary_start + summary.size();
  // Footer: its CRC covers the summary, the summary offsets and the footer up to the CRC field.
  Bytes footer_head;
  footer_head.u8(kFooter)
      .u64(8 + 8 + 4)
      .u64(summary.size() ? summary_start : 0)
      .u64(offsets.size() ? summary_offset_start : 0);
  std::uint32_t crc = crc32(summary.str());
  crc = crc32(offsets.str(), crc);
  crc = crc32(footer_head.str(), crc);
  Bytes tail;
  tail.raw(summary.str()).raw(offsets.str()).raw(footer_head.str()).u32(crc);
  tail.raw(std::string_view(kMagic, sizeof kMagic));
  w.emit(tail.str());
  w.out.flush();
  if (!w.out) throw std::runtime_error("mcap: writing the file failed");
  w.stats.bytes = w.position;
  return w.stats;
}

}  // namespace formation::mcap
