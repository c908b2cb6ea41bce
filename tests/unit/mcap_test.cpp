// The MCAP writer's layout against the spec (https://mcap.dev/spec): records
// walked from both ends, the Message Index offsets, the summary's offsets and
// CRC. tests/view/mcap_check.js reads whole exports with Foxglove's reader.

#include <gtest/gtest.h>

#include <cstring>
#include <sstream>
#include <vector>

#include "formation/mcap/writer.h"

namespace formation::mcap {
namespace {

constexpr char kMagic[] = "\x89MCAP0\r\n";

std::uint64_t le(const std::string& b, std::size_t at, int n) {
  std::uint64_t v = 0;
  for (int i = n - 1; i >= 0; --i) v = (v << 8) | static_cast<unsigned char>(b.at(at + i));
  return v;
}

struct Record {
  std::uint8_t op;
  std::size_t at;       ///< offset of its opcode
  std::size_t content;  ///< offset of its content
  std::uint64_t length;
};

/// The records from `from` to `to`, each <op><u64 length><content>.
std::vector<Record> walk(const std::string& b, std::size_t from, std::size_t to) {
  std::vector<Record> out;
  for (std::size_t i = from; i < to;) {
    Record r{static_cast<std::uint8_t>(b.at(i)), i, i + 9, le(b, i + 1, 8)};
    out.push_back(r);
    i = r.content + r.length;
  }
  return out;
}

std::vector<std::uint8_t> ops(const std::vector<Record>& rs) {
  std::vector<std::uint8_t> o;
  for (const auto& r : rs) o.push_back(r.op);
  return o;
}

std::string write_two_messages(Compression c) {
  std::ostringstream out(std::ios::binary);
  WriterOptions o;
  o.compression = c;
  Writer w(out, o);
  const auto s = w.add_schema("pkg.Msg", "protobuf", "schema-bytes");
  const auto ch = w.add_channel(s, "/a", "protobuf", {{"k", "v"}});
  w.write(ch, 1, 2000, 1990, "second");  // out of order: the index sorts by log time
  w.write(ch, 2, 1000, 990, "first");
  const Statistics st = w.close();
  EXPECT_EQ(st.messages, 2u);
  EXPECT_EQ(st.chunks, 1u);
  EXPECT_EQ(st.bytes, out.str().size());
  return out.str();
}

TEST(McapWriter, StartsAndEndsWithTheMagic) {
  const std::string b = write_two_messages(Compression::kNone);

  ASSERT_GT(b.size(), 16u);
  EXPECT_EQ(b.substr(0, 8), std::string(kMagic, 8));
  EXPECT_EQ(b.substr(b.size() - 8), std::string(kMagic, 8));
}

TEST(McapWriter, DataSectionIsHeaderSchemaChannelChunkIndexDataEnd) {
  const std::string b = write_two_messages(Compression::kNone);
  const std::size_t footer = b.size() - 8 - (1 + 8 + 20);
  const std::uint64_t summary_start = le(b, footer + 9, 8);

  const auto data = walk(b, 8, summary_start);

  EXPECT_EQ(ops(data), (std::vector<std::uint8_t>{0x01, 0x03, 0x04, 0x06, 0x07, 0x0F}));
}

TEST(McapWriter, MessageIndexPointsAtTheMessagesInLogTimeOrder) {
  const std::string b = write_two_messages(Compression::kNone);
  const std::size_t footer = b.size() - 8 - (1 + 8 + 20);
  const auto data = walk(b, 8, le(b, footer + 9, 8));
  const Record& chunk = data[3];
  const Record& index = data[4];
  // Chunk: start, end, uncompressed size, crc, compression "" (4 + 0), records (8 + N).
  EXPECT_EQ(le(b, chunk.content, 8), 1000u);
  EXPECT_EQ(le(b, chunk.content + 8, 8), 2000u);
  const std::size_t records = chunk.content + 8 + 8 + 8 + 4 + 4 + 8;
  const std::string inner = b.substr(records, le(b, records - 8, 8));
  EXPECT_EQ(le(b, chunk.content + 24, 4), crc32(inner));

  // Message Index: channel, then an array of (log_time, offset).
  ASSERT_EQ(le(b, index.content + 2, 4), 32u);
  const std::uint64_t t0 = le(b, index.content + 6, 8), off0 = le(b, index.content + 14, 8);
  const std::uint64_t t1 = le(b, index.content + 22, 8), off1 = le(b, index.content + 30, 8);

  EXPECT_EQ(t0, 1000u);
  EXPECT_EQ(t1, 2000u);
  EXPECT_EQ(inner.at(off0), '\x05');  // a Message record
  EXPECT_EQ(le(inner, off0 + 9 + 2 + 4, 8), 1000u);
  EXPECT_EQ(inner.substr(off0 + 9 + 2 + 4 + 8 + 8, 5), "first");
  EXPECT_EQ(le(inner, off1 + 9 + 2 + 4, 8), 2000u);
}

TEST(McapWriter, SummaryOffsetsCoverEachGroupAndTheCrcHolds) {
  const std::string b = write_two_messages(Compression::kZstd);
  const std::size_t footer = b.size() - 8 - (1 + 8 + 20);
  const std::uint64_t summary_start = le(b, footer + 9, 8), offsets_start = le(b, footer + 17, 8);

  const auto summary = walk(b, summary_start, offsets_start);
  const auto offsets = walk(b, offsets_start, footer);

  EXPECT_EQ(ops(summary), (std::vector<std::uint8_t>{0x03, 0x04, 0x0B, 0x08}));
  ASSERT_EQ(offsets.size(), 4u);
  for (std::size_t i = 0; i < offsets.size(); ++i) {
    EXPECT_EQ(static_cast<std::uint8_t>(b.at(offsets[i].content)), summary[i].op);
    EXPECT_EQ(le(b, offsets[i].content + 1, 8), summary[i].at);
    EXPECT_EQ(le(b, offsets[i].content + 9, 8), summary[i].length + 9);
  }
  const std::uint32_t crc = crc32(b.substr(summary_start, footer + 9 + 16 - summary_start));
  EXPECT_EQ(le(b, footer + 25, 4), crc);
}

TEST(McapWriter, ChunkIndexLocatesTheChunkAndItsMessageIndex) {
  const std::string b = write_two_messages(Compression::kZstd);
  const std::size_t footer = b.size() - 8 - (1 + 8 + 20);
  const auto data = walk(b, 8, le(b, footer + 9, 8));
  const auto summary = walk(b, le(b, footer + 9, 8), le(b, footer + 17, 8));
  const Record& ci = summary[3];

  EXPECT_EQ(le(b, ci.content + 16, 8), data[3].at);          // chunk_start_offset
  EXPECT_EQ(le(b, ci.content + 24, 8), data[3].length + 9);  // chunk_length
  EXPECT_EQ(le(b, ci.content + 32, 4), 10u);                 // one (channel, offset) pair
  EXPECT_EQ(le(b, ci.content + 36, 2), 1u);                  // channel 1
  EXPECT_EQ(le(b, ci.content + 38, 8), data[4].at);          // its Message Index
  EXPECT_EQ(le(b, ci.content + 46, 8), data[4].length + 9);  // message_index_length
  EXPECT_EQ(b.substr(ci.content + 58, 4), "zstd");
}

TEST(McapWriter, NoMessagesIsAValidEmptyFile) {
  std::ostringstream out(std::ios::binary);
  Writer w(out);

  const Statistics st = w.close();

  const std::string b = out.str();
  const std::size_t footer = b.size() - 8 - (1 + 8 + 20);
  EXPECT_EQ(st.messages, 0u);
  EXPECT_EQ(ops(walk(b, 8, le(b, footer + 9, 8))), (std::vector<std::uint8_t>{0x01, 0x0F}));
}

TEST(McapWriterOptions, ValidateNamesTheBadField) {
  WriterOptions o;
  o.zstd_level = 0;

  const auto err = o.validate();

  ASSERT_TRUE(err.has_value());
  EXPECT_NE(err->find("zstd_level"), std::string::npos);
}

}  // namespace
}  // namespace formation::mcap
