#include "model/data/bvh_reader.h"

#include <algorithm>
#include <cfloat>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <system_error>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "model/util/file.h"

namespace mixmatch {
namespace {

constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

bool IsSpace(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\v' || c == '\f';
}
bool IsLineSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

// Whitespace-separated tokens with their line numbers; '{' and '}' are tokens on their own.
class Lexer {
 public:
  struct Token {
    absl::string_view text;  // empty at the end of the input
    int line = 0;
  };

  explicit Lexer(absl::string_view text) : text_(text) {}

  Token Next() {
    while (pos_ < text_.size() && IsSpace(text_[pos_])) {
      if (text_[pos_] == '\n') ++line_;
      ++pos_;
    }
    if (pos_ == text_.size()) return {absl::string_view(), last_line_};
    const size_t start = pos_;
    if (text_[pos_] == '{' || text_[pos_] == '}') {
      ++pos_;
    } else {
      while (pos_ < text_.size() && !IsSpace(text_[pos_]) && text_[pos_] != '{' &&
             text_[pos_] != '}') {
        ++pos_;
      }
    }
    last_line_ = line_;
    return {text_.substr(start, pos_ - start), line_};
  }

  // The next token if it is on `line`; otherwise an empty token and nothing is consumed.
  Token NextOnLine(int line) {
    const size_t saved_pos = pos_;
    const int saved_line = line_, saved_last = last_line_;
    Token t = Next();
    if (t.text.empty() || t.line != line) {
      pos_ = saved_pos, line_ = saved_line, last_line_ = saved_last;
      return {absl::string_view(), line};
    }
    return t;
  }

  size_t pos() const { return pos_; }
  int line() const { return line_; }
  // Line of the last token returned (used for errors at the end of the input).
  int last_line() const { return last_line_; }

 private:
  absl::string_view text_;
  size_t pos_ = 0;
  int line_ = 1;
  int last_line_ = 1;
};

enum class NumberError { kOk, kNotANumber, kNonFinite, kOutOfRange };

// A decimal floating-point number that fits a float (channel values are stored as floats).
NumberError ParseNumber(absl::string_view tok, double* out) {
  const char* first = tok.data();
  const char* last = tok.data() + tok.size();
  if (first != last && *first == '+') {
    ++first;  // from_chars takes no '+'; "+-1" stays invalid
    if (first != last && (*first == '+' || *first == '-')) return NumberError::kNotANumber;
  }
  double v = 0.0;
  const std::from_chars_result r = std::from_chars(first, last, v, std::chars_format::general);
  if (r.ec == std::errc::result_out_of_range) return NumberError::kOutOfRange;
  if (r.ec != std::errc() || r.ptr != last) return NumberError::kNotANumber;
  if (!std::isfinite(v)) return NumberError::kNonFinite;
  if (std::fabs(v) > FLT_MAX) return NumberError::kOutOfRange;
  *out = v;
  return NumberError::kOk;
}

std::string NumberErrorMessage(NumberError e, absl::string_view what, absl::string_view tok) {
  switch (e) {
    case NumberError::kNonFinite:
      return absl::StrCat("non-finite ", what, " '", tok, "'");
    case NumberError::kOutOfRange:
      return absl::StrCat(what, " '", tok, "' is out of range");
    default:
      return absl::StrCat("expected a number for ", what, ", found '", tok, "'");
  }
}

bool ParseChannel(absl::string_view name, BvhChannel* out) {
  static constexpr struct {
    const char* name;
    BvhChannel channel;
  } kChannels[] = {{"Xposition", BvhChannel::kXposition}, {"Yposition", BvhChannel::kYposition},
                   {"Zposition", BvhChannel::kZposition}, {"Xrotation", BvhChannel::kXrotation},
                   {"Yrotation", BvhChannel::kYrotation}, {"Zrotation", BvhChannel::kZrotation}};
  for (const auto& c : kChannels) {
    if (name == c.name) {
      *out = c.channel;
      return true;
    }
  }
  return false;
}

bool IsPosition(BvhChannel c) { return static_cast<int>(c) < 3; }
int Axis(BvhChannel c) { return static_cast<int>(c) % 3; }

// r = r * E, where E is the right-handed rotation by `degrees` about axis 0 (X), 1 (Y) or 2 (Z),
// e.g. E_z(90) maps (1, 0, 0) to (0, 1, 0). E only mixes two columns of r, which is all this does.
void RotateIntrinsic(int axis, double degrees, Eigen::Matrix3d* r) {
  const double a = degrees * kDegToRad;
  const double c = std::cos(a), s = std::sin(a);
  // The two columns E mixes: for E_x columns 1, 2; E_y columns 2, 0; E_z columns 0, 1, each as
  // (u, v) -> (c u + s v, -s u + c v).
  const int u = (axis + 1) % 3, v = (axis + 2) % 3;
  const Eigen::Vector3d cu = r->col(u), cv = r->col(v);
  r->col(u) = c * cu + s * cv;
  r->col(v) = c * cv - s * cu;
}

// Forward kinematics of one frame. values: the frame's C channel values; out: 3J floats.
// Scratch vectors are resized as needed, so one pair serves a whole file.
// REQUIRES: joints validated (parents before children, channel columns in range).
void ForwardKinematicsFrame(const std::vector<BvhJoint>& joints, const double* values, double scale,
                            std::vector<Eigen::Matrix3d>* world_rot,
                            std::vector<Eigen::Vector3d>* world_pos, float* out) {
  const size_t n = joints.size();
  world_rot->resize(n);
  world_pos->resize(n);
  for (size_t j = 0; j < n; ++j) {
    const BvhJoint& joint = joints[j];
    Eigen::Vector3d t = joint.offset;
    Eigen::Matrix3d r = Eigen::Matrix3d::Identity();
    for (size_t k = 0; k < joint.channels.size(); ++k) {
      const BvhChannel c = joint.channels[k];
      const double v = values[joint.first_channel + static_cast<int>(k)];
      if (IsPosition(c)) {
        t[Axis(c)] = v;
      } else {
        RotateIntrinsic(Axis(c), v, &r);
      }
    }
    if (joint.parent < 0) {
      (*world_pos)[j] = t;
      (*world_rot)[j] = r;
    } else {
      const Eigen::Matrix3d& wp = (*world_rot)[joint.parent];
      (*world_pos)[j] = (*world_pos)[joint.parent] + wp * t;
      (*world_rot)[j] = wp * r;
    }
    const Eigen::Vector3d p = (*world_pos)[j] * scale;
    out[3 * j] = static_cast<float>(p.x());
    out[3 * j + 1] = static_cast<float>(p.y());
    out[3 * j + 2] = static_cast<float>(p.z());
  }
}

absl::Status ValidateJoints(const std::vector<BvhJoint>& joints, int num_channels) {
  for (size_t j = 0; j < joints.size(); ++j) {
    const BvhJoint& joint = joints[j];
    if (joint.parent < -1 || joint.parent >= static_cast<int>(j)) {
      return absl::InvalidArgumentError(absl::StrCat("BVH joint ", joint.name, " has parent ",
                                                     joint.parent,
                                                     "; parents must come before their children"));
    }
    if (joint.first_channel < 0 ||
        joint.first_channel + static_cast<int64_t>(joint.channels.size()) > num_channels) {
      return absl::InvalidArgumentError(absl::StrCat("BVH joint ", joint.name,
                                                     " has channels outside the ", num_channels,
                                                     " columns of the channel values"));
    }
  }
  return absl::OkStatus();
}

// Recursive-descent parse of the hierarchy with an explicit stack (no recursion, so nesting
// depth is bounded only by kBvhMaxJoints).
class Parser {
 public:
  Parser(absl::string_view text, absl::string_view source, const BvhOptions& options)
      : text_(text), source_(source), options_(options), lex_(text) {}

  absl::StatusOr<BvhMotion> Parse();

 private:
  struct Block {
    int joint = -1;  // index into joints_, or -1 for an End Site that is not kept
    bool end_site = false;
    bool has_offset = false;
    bool has_channels = false;
    int line = 0;  // line of the ROOT / JOINT / End keyword
    std::string name;
  };

  absl::Status Error(int line, absl::string_view message) const {
    return ParseError(source_, line, message);
  }
  absl::Status ParseHierarchy();
  absl::Status OpenBlock(absl::string_view keyword, int line, bool end_site);
  absl::Status ParseOffset(int line, Block* block);
  absl::Status ParseChannels(int line, Block* block);
  absl::Status ParseMotionHeader();
  absl::Status ParseFrames();
  absl::Status AddJoint(BvhJoint joint);

  absl::string_view text_;
  absl::string_view source_;
  const BvhOptions& options_;
  Lexer lex_;
  std::vector<Block> stack_;
  std::vector<BvhJoint> joints_;
  absl::flat_hash_map<std::string, int> joint_by_name_;
  int num_channels_ = 0;
  int64_t num_frames_ = 0;
  int extra_frame_lines_ = 0;
  int frames_line_ = 0;
  double frame_time_ = 0.0;
  Frames channel_values_;
  Frames positions_;
};

absl::Status Parser::AddJoint(BvhJoint joint) {
  if (static_cast<int>(joints_.size()) >= kBvhMaxJoints) {
    return Error(joint.line, absl::StrCat("more than ", kBvhMaxJoints, " joints"));
  }
  auto [it, inserted] = joint_by_name_.emplace(joint.name, static_cast<int>(joints_.size()));
  if (!inserted) {
    return Error(joint.line, absl::StrCat("duplicate joint name ", joint.name, " (first on line ",
                                          joints_[it->second].line, ")"));
  }
  joints_.push_back(std::move(joint));
  return absl::OkStatus();
}

absl::Status Parser::OpenBlock(absl::string_view keyword, int line, bool end_site) {
  Block block;
  block.end_site = end_site;
  block.line = line;
  const int parent = stack_.empty() ? -1 : stack_.back().joint;
  if (end_site) {
    const Lexer::Token site = lex_.NextOnLine(line);
    if (site.text != "Site") return Error(line, "expected 'End Site'");
    block.name = absl::StrCat(joints_[parent].name, "_end");
    if (options_.include_end_sites) {
      BvhJoint joint;
      joint.name = block.name;
      joint.parent = parent;
      joint.end_site = true;
      joint.line = line;
      joint.first_channel = num_channels_;
      block.joint = static_cast<int>(joints_.size());
      if (absl::Status s = AddJoint(std::move(joint)); !s.ok()) return s;
    }
  } else {
    const Lexer::Token name = lex_.NextOnLine(line);
    if (name.text.empty() || name.text == "{" || name.text == "}") {
      return Error(line, absl::StrCat(keyword, " needs a name on its line"));
    }
    BvhJoint joint;
    joint.name = std::string(name.text);
    joint.parent = parent;
    joint.line = line;
    joint.first_channel = num_channels_;
    block.name = joint.name;
    block.joint = static_cast<int>(joints_.size());
    if (absl::Status s = AddJoint(std::move(joint)); !s.ok()) return s;
  }
  const Lexer::Token brace = lex_.Next();
  if (brace.text != "{") {
    return Error(brace.text.empty() ? line : brace.line,
                 absl::StrCat("expected '{' after ", keyword, " ", block.name, ", found '",
                              brace.text, "'"));
  }
  stack_.push_back(std::move(block));
  return absl::OkStatus();
}

absl::Status Parser::ParseOffset(int line, Block* block) {
  if (block->has_offset) return Error(line, absl::StrCat("second OFFSET in ", block->name));
  block->has_offset = true;
  Eigen::Vector3d offset;
  for (int i = 0; i < 3; ++i) {
    const Lexer::Token t = lex_.NextOnLine(line);
    if (t.text.empty()) return Error(line, "bad OFFSET: expected 3 numbers on the OFFSET line");
    const NumberError e = ParseNumber(t.text, &offset[i]);
    if (e != NumberError::kOk) {
      return Error(line, absl::StrCat("bad OFFSET: ", NumberErrorMessage(e, "OFFSET", t.text)));
    }
  }
  const Lexer::Token extra = lex_.NextOnLine(line);
  if (!extra.text.empty()) {
    return Error(line, absl::StrCat("bad OFFSET: more than 3 values ('", extra.text, "')"));
  }
  if (block->joint >= 0) joints_[block->joint].offset = offset;
  return absl::OkStatus();
}

absl::Status Parser::ParseChannels(int line, Block* block) {
  if (block->end_site) return Error(line, "an End Site has no CHANNELS");
  if (block->has_channels) return Error(line, absl::StrCat("second CHANNELS in ", block->name));
  block->has_channels = true;
  const Lexer::Token count_tok = lex_.NextOnLine(line);
  int count = -1;
  if (!count_tok.text.empty()) {
    const char* end = count_tok.text.data() + count_tok.text.size();
    const std::from_chars_result r = std::from_chars(count_tok.text.data(), end, count);
    if (r.ec != std::errc() || r.ptr != end) count = -1;
  }
  if (count < 0 || count > 6) {
    return Error(line, absl::StrCat("bad CHANNELS count '", count_tok.text, "' (expected 0 to 6)"));
  }
  BvhJoint& joint = joints_[block->joint];
  joint.first_channel = num_channels_;
  for (int i = 0; i < count; ++i) {
    const Lexer::Token t = lex_.NextOnLine(line);
    if (t.text.empty()) {
      return Error(line, absl::StrCat("CHANNELS ", count, " lists only ", i, " channel names"));
    }
    BvhChannel c;
    if (!ParseChannel(t.text, &c)) {
      return Error(line, absl::StrCat("unknown channel name '", t.text, "'"));
    }
    for (BvhChannel prev : joint.channels) {
      if (prev == c) return Error(line, absl::StrCat("channel ", t.text, " listed twice"));
    }
    joint.channels.push_back(c);
  }
  const Lexer::Token extra = lex_.NextOnLine(line);
  if (!extra.text.empty()) {
    return Error(line, absl::StrCat("CHANNELS ", count, " lists more than ", count,
                                    " channel names ('", extra.text, "')"));
  }
  num_channels_ += count;
  return absl::OkStatus();
}

absl::Status Parser::ParseHierarchy() {
  Lexer::Token t = lex_.Next();
  if (t.text.empty()) return Error(1, "empty file: expected HIERARCHY");
  if (t.text != "HIERARCHY") {
    return Error(t.line, absl::StrCat("expected HIERARCHY, found '", t.text, "'"));
  }
  t = lex_.Next();
  if (t.text.empty() || t.text == "MOTION") {
    return Error(t.line, "empty hierarchy: no ROOT after HIERARCHY");
  }
  if (t.text != "ROOT") return Error(t.line, absl::StrCat("expected ROOT, found '", t.text, "'"));
  if (absl::Status s = OpenBlock("ROOT", t.line, /*end_site=*/false); !s.ok()) return s;
  while (!stack_.empty()) {
    t = lex_.Next();
    Block& block = stack_.back();
    absl::Status s;
    if (t.text.empty()) {
      return Error(t.line, absl::StrCat("missing '}': the block of ", block.name,
                                        " opened on line ", block.line, " is not closed"));
    } else if (t.text == "OFFSET") {
      s = ParseOffset(t.line, &block);
    } else if (t.text == "CHANNELS") {
      s = ParseChannels(t.line, &block);
    } else if (t.text == "JOINT" || t.text == "End") {
      if (block.end_site) return Error(t.line, "an End Site has no children");
      s = OpenBlock(t.text, t.line, /*end_site=*/t.text == "End");
    } else if (t.text == "}") {
      if (!block.has_offset) return Error(block.line, absl::StrCat(block.name, " has no OFFSET"));
      stack_.pop_back();
    } else if (t.text == "MOTION" || t.text == "ROOT") {
      return Error(t.line,
                   absl::StrCat("missing '}': the block of ", block.name, " opened on line ",
                                block.line, " is not closed before ", t.text));
    } else if (t.text == "{") {
      return Error(t.line, "unexpected '{'");
    } else {
      return Error(t.line, absl::StrCat("unknown keyword '", t.text, "'"));
    }
    if (!s.ok()) return s;
  }
  t = lex_.Next();
  if (t.text.empty()) return Error(t.line, "missing MOTION section after the hierarchy");
  if (t.text == "ROOT") {
    return Error(t.line, "a second ROOT: only one skeleton per file is supported");
  }
  if (t.text == "}") return Error(t.line, "unexpected '}' (one too many)");
  if (t.text != "MOTION") {
    return Error(t.line, absl::StrCat("expected MOTION, found '", t.text, "'"));
  }
  return absl::OkStatus();
}

absl::Status Parser::ParseMotionHeader() {
  // "Frames: N" (also "Frames:N").
  Lexer::Token t = lex_.Next();
  if (!absl::StartsWith(t.text, "Frames:")) {
    return Error(t.line, absl::StrCat("expected 'Frames:' after MOTION, found '", t.text, "'"));
  }
  frames_line_ = t.line;
  absl::string_view value = t.text.substr(7);
  if (value.empty()) value = lex_.NextOnLine(t.line).text;
  {
    const char* end = value.data() + value.size();
    const std::from_chars_result r = std::from_chars(value.data(), end, num_frames_);
    if (value.empty() || r.ec != std::errc() || r.ptr != end || num_frames_ < 0) {
      return Error(t.line, absl::StrCat("bad Frames: value '", value, "'"));
    }
  }
  // "Frame Time: dt" (also "Frame Time:dt").
  t = lex_.Next();
  const int time_line = t.line;
  if (t.text != "Frame") {
    return Error(t.line, absl::StrCat("expected 'Frame Time:', found '", t.text, "'"));
  }
  t = lex_.NextOnLine(time_line);
  if (!absl::StartsWith(t.text, "Time:")) return Error(time_line, "expected 'Frame Time:'");
  value = t.text.substr(5);
  if (value.empty()) value = lex_.NextOnLine(time_line).text;
  const NumberError e = ParseNumber(value, &frame_time_);
  if (value.empty() || e != NumberError::kOk) {
    return Error(time_line, NumberErrorMessage(e, "Frame Time", value));
  }
  if (frame_time_ <= 0.0) {
    return Error(time_line, absl::StrCat("Frame Time must be positive, found ", value));
  }
  const Lexer::Token extra = lex_.NextOnLine(time_line);
  if (!extra.text.empty()) {
    return Error(time_line, absl::StrCat("unexpected '", extra.text, "' after Frame Time"));
  }
  // Bounds, before anything is allocated from the counts.
  if (num_channels_ == 0 && num_frames_ > 0) {
    return Error(frames_line_, "the hierarchy has no channels, so Frames: must be 0");
  }
  // A frame line holds C numbers and C separators, so needs at least 2C bytes.
  const int64_t remaining = static_cast<int64_t>(text_.size() - lex_.pos());
  if (num_channels_ > 0 && num_frames_ > remaining / (2 * num_channels_) + 1) {
    return Error(frames_line_, absl::StrCat("Frames: ", num_frames_,
                                            " but the rest of the file cannot hold that many "
                                            "frame lines of ",
                                            num_channels_, " values"));
  }
  if (num_frames_ * 3 * static_cast<int64_t>(joints_.size()) > kBvhMaxPositionValues) {
    return Error(frames_line_, absl::StrCat("Frames: ", num_frames_, " x ", joints_.size(),
                                            " joints is too large"));
  }
  return absl::OkStatus();
}

absl::Status Parser::ParseFrames() {
  const int64_t t_count = num_frames_;
  const int c_count = num_channels_;
  channel_values_.resize(t_count, c_count);
  positions_.resize(t_count, 3 * static_cast<int64_t>(joints_.size()));
  std::vector<double> row(c_count);
  std::vector<Eigen::Matrix3d> world_rot;
  std::vector<Eigen::Vector3d> world_pos;

  // The lexer stopped right after the Frame Time value; frame lines start on the next line.
  const char* p = text_.data() + lex_.pos();
  const char* const end = text_.data() + text_.size();
  int line = lex_.line();
  {
    const void* nl = std::memchr(p, '\n', end - p);
    p = nl == nullptr ? end : static_cast<const char*>(nl) + 1;
    ++line;
  }
  int64_t frame = 0;
  for (; p < end; ++line) {
    const void* nl = std::memchr(p, '\n', end - p);
    const char* eol = nl == nullptr ? end : static_cast<const char*>(nl);
    int count = 0;
    while (true) {
      while (p < eol && IsLineSpace(*p)) ++p;
      if (p == eol) break;
      const char* tok_end = p;
      while (tok_end < eol && !IsLineSpace(*tok_end)) ++tok_end;
      if (count == c_count) {
        // Count the rest for the message.
        int total = count;
        for (const char* q = p; q < eol;) {
          while (q < eol && IsLineSpace(*q)) ++q;
          if (q == eol) break;
          ++total;
          while (q < eol && !IsLineSpace(*q)) ++q;
        }
        return Error(line, absl::StrCat("frame line has ", total, " values, expected ", c_count,
                                        " (one per channel)"));
      }
      const absl::string_view tok(p, static_cast<size_t>(tok_end - p));
      const NumberError e = ParseNumber(tok, &row[count]);
      if (e != NumberError::kOk) {
        return Error(line, NumberErrorMessage(e, absl::StrCat("channel value ", count + 1), tok));
      }
      ++count;
      p = tok_end;
    }
    p = eol == end ? end : eol + 1;
    if (count == 0) continue;  // blank line
    if (count != c_count) {
      return Error(line, absl::StrCat("frame line has ", count, " values, expected ", c_count,
                                      " (one per channel)"));
    }
    if (frame == t_count) {
      // A well-formed line after the last frame (some exporters write one more than Frames:).
      if (options_.strict_frame_count) {
        return Error(line, absl::StrCat("more frame lines than Frames: ", t_count, " (line ",
                                        frames_line_, ")"));
      }
      ++extra_frame_lines_;
      continue;
    }
    for (int c = 0; c < c_count; ++c) channel_values_(frame, c) = static_cast<float>(row[c]);
    float* out = positions_.row(frame).data();
    ForwardKinematicsFrame(joints_, row.data(), options_.scale, &world_rot, &world_pos, out);
    for (int64_t k = 0; k < positions_.cols(); ++k) {
      if (!std::isfinite(out[k])) {
        return Error(line, "joint positions overflow (values too large)");
      }
    }
    ++frame;
  }
  if (frame < t_count) {
    return Error(frames_line_,
                 absl::StrCat("Frames: ", t_count, " but only ", frame, " frame lines follow"));
  }
  return absl::OkStatus();
}

absl::StatusOr<BvhMotion> Parser::Parse() {
  if (!std::isfinite(options_.scale)) {
    return absl::InvalidArgumentError(absl::StrCat(source_, ": BvhOptions::scale is not finite"));
  }
  if (absl::Status s = ParseHierarchy(); !s.ok()) return s;
  if (absl::Status s = ParseMotionHeader(); !s.ok()) return s;
  if (absl::Status s = ParseFrames(); !s.ok()) return s;

  BvhMotion motion;
  if (options_.skeleton != nullptr) {
    const Skeleton& sk = *options_.skeleton;
    if (sk.num_joints() != static_cast<int>(joints_.size())) {
      return Error(joints_.front().line,
                   absl::StrCat("the hierarchy has ", joints_.size(), " joints, skeleton ",
                                sk.name(), " has ", sk.num_joints()));
    }
    for (size_t j = 0; j < joints_.size(); ++j) {
      if (sk.joint_names()[j] != joints_[j].name || sk.parents()[j] != joints_[j].parent) {
        return Error(joints_[j].line,
                     absl::StrCat("joint ", j, " (", joints_[j].name, ") does not match skeleton ",
                                  sk.name(), " (joint ", sk.joint_names()[j], ")"));
      }
    }
    motion.skeleton = options_.skeleton;
  } else {
    std::vector<std::string> names;
    std::vector<int> parents;
    names.reserve(joints_.size());
    for (const BvhJoint& j : joints_) {
      names.push_back(j.name);
      parents.push_back(j.parent);
    }
    absl::StatusOr<Skeleton> sk =
        Skeleton::Create(options_.skeleton_name, std::move(names), std::move(parents), {});
    if (!sk.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(source_, ": ", sk.status().message()));
    }
    motion.skeleton = std::make_shared<const Skeleton>(*std::move(sk));
  }
  motion.joints = std::move(joints_);
  motion.frame_time = frame_time_;
  motion.num_frames = static_cast<int>(num_frames_);
  motion.num_channels = num_channels_;
  motion.extra_frame_lines = extra_frame_lines_;
  motion.channel_values = std::move(channel_values_);
  motion.positions = std::move(positions_);
  return motion;
}

bool SameHierarchy(const Skeleton& a, const Skeleton& b) {
  return a.joint_names() == b.joint_names() && a.parents() == b.parents();
}

absl::Status CheckTextName(absl::string_view what, absl::string_view name) {
  bool ok = !name.empty() && name != "-";
  for (char c : name) ok = ok && !absl::ascii_isspace(static_cast<unsigned char>(c)) && c != '#';
  if (!ok) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, " '", name, "' cannot be written in the skeleton text format"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::string_view BvhChannelName(BvhChannel channel) {
  switch (channel) {
    case BvhChannel::kXposition:
      return "Xposition";
    case BvhChannel::kYposition:
      return "Yposition";
    case BvhChannel::kZposition:
      return "Zposition";
    case BvhChannel::kXrotation:
      return "Xrotation";
    case BvhChannel::kYrotation:
      return "Yrotation";
    case BvhChannel::kZrotation:
      return "Zrotation";
  }
  return "?";
}

absl::StatusOr<BvhMotion> ParseBvh(absl::string_view text, absl::string_view source,
                                   const BvhOptions& options) {
  if (text.size() > static_cast<size_t>(INT32_MAX)) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": file larger than 2 GiB"));
  }
  Parser parser(text, source, options);
  return parser.Parse();
}

absl::StatusOr<BvhMotion> ReadBvhFile(const std::string& path, const BvhOptions& options) {
  absl::StatusOr<std::string> text = ReadFileToString(path);
  if (!text.ok()) return text.status();
  return ParseBvh(*text, path, options);
}

absl::StatusOr<Frames> BvhForwardKinematics(const std::vector<BvhJoint>& joints,
                                            const Frames& channel_values, double scale) {
  if (!std::isfinite(scale)) return absl::InvalidArgumentError("scale is not finite");
  int num_channels = 0;
  for (const BvhJoint& j : joints) num_channels += static_cast<int>(j.channels.size());
  if (channel_values.cols() != num_channels) {
    return absl::InvalidArgumentError(absl::StrCat("channel values have ", channel_values.cols(),
                                                   " columns, the joints have ", num_channels,
                                                   " channels"));
  }
  if (absl::Status s = ValidateJoints(joints, num_channels); !s.ok()) return s;
  Frames positions(channel_values.rows(), 3 * static_cast<int64_t>(joints.size()));
  std::vector<double> row(num_channels);
  std::vector<Eigen::Matrix3d> world_rot;
  std::vector<Eigen::Vector3d> world_pos;
  for (int64_t t = 0; t < channel_values.rows(); ++t) {
    for (int c = 0; c < num_channels; ++c) row[c] = channel_values(t, c);
    ForwardKinematicsFrame(joints, row.data(), scale, &world_rot, &world_pos,
                           positions.row(t).data());
  }
  return positions;
}

absl::Status SetBvhBodyParts(std::vector<BodyPart> parts, BvhMotion* motion) {
  const Skeleton& old = *motion->skeleton;
  absl::StatusOr<Skeleton> sk =
      Skeleton::Create(old.name(), old.joint_names(), old.parents(), std::move(parts));
  if (!sk.ok()) return sk.status();
  motion->skeleton = std::make_shared<const Skeleton>(*std::move(sk));
  return absl::OkStatus();
}

absl::StatusOr<std::string> BvhSkeletonText(const BvhMotion& motion) {
  if (motion.skeleton == nullptr) return absl::InvalidArgumentError("BVH motion has no skeleton");
  const Skeleton& sk = *motion.skeleton;
  if (absl::Status s = CheckTextName("skeleton name", sk.name()); !s.ok()) return s;
  for (const std::string& name : sk.joint_names()) {
    if (absl::Status s = CheckTextName("joint name", name); !s.ok()) return s;
  }
  for (const BodyPart& part : sk.parts()) {
    if (absl::Status s = CheckTextName("part name", part.name); !s.ok()) return s;
  }
  std::string text =
      absl::StrCat("# Skeleton of a BVH hierarchy (", sk.num_joints(), " joints).\n", sk.ToText());
  // The format is simple, but check that the text reads back as the same skeleton.
  absl::StatusOr<Skeleton> back = ParseSkeletonText(text, sk.name());
  if (!back.ok()) return back.status();
  if (!SameHierarchy(*back, sk) || back->parts().size() != sk.parts().size()) {
    return absl::InternalError(absl::StrCat("skeleton ", sk.name(), " does not round-trip"));
  }
  return text;
}

absl::Status WriteBvhSkeletonFile(const BvhMotion& motion, const std::string& path) {
  absl::StatusOr<std::string> text = BvhSkeletonText(motion);
  if (!text.ok()) return text.status();
  return WriteFileAtomic(path, *text);
}

absl::StatusOr<MotionSequence> MakeTwoPersonSequence(const BvhMotion& leader,
                                                     const BvhMotion& follower, std::string id,
                                                     const TwoPersonOptions& options) {
  if (leader.skeleton == nullptr || follower.skeleton == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat(id, ": BVH motion without a skeleton"));
  }
  if (!SameHierarchy(*leader.skeleton, *follower.skeleton)) {
    return absl::InvalidArgumentError(absl::StrCat(
        id, ": leader and follower skeletons differ (", leader.skeleton->num_joints(), " vs ",
        follower.skeleton->num_joints(), " joints, or different names or parents)"));
  }
  if (leader.positions.rows() != leader.num_frames ||
      follower.positions.rows() != follower.num_frames ||
      leader.positions.cols() != 3 * leader.skeleton->num_joints() ||
      follower.positions.cols() != 3 * follower.skeleton->num_joints()) {
    return absl::InvalidArgumentError(absl::StrCat(id, ": positions do not match the skeleton"));
  }
  if (!(leader.frame_time > 0.0) ||
      std::fabs(leader.frame_time - follower.frame_time) > 1e-3 * leader.frame_time) {
    return absl::InvalidArgumentError(absl::StrCat(id, ": frame times differ (", leader.frame_time,
                                                   " vs ", follower.frame_time, " s)"));
  }
  int frames = leader.num_frames;
  if (leader.num_frames != follower.num_frames) {
    if (!options.trim_to_shorter) {
      return absl::InvalidArgumentError(absl::StrCat(id, ": leader has ", leader.num_frames,
                                                     " frames, follower ", follower.num_frames));
    }
    frames = std::min(leader.num_frames, follower.num_frames);
  }
  MotionSequence seq;
  seq.skeleton = leader.skeleton;
  seq.id = std::move(id);
  seq.fps = 1.0 / leader.frame_time;
  seq.units = Units::kMetres;
  seq.persons[0] = leader.positions.topRows(frames);
  seq.persons[1] = follower.positions.topRows(frames);
  seq.leader = 0;
  seq.frame_indices.resize(frames);
  for (int t = 0; t < frames; ++t) seq.frame_indices[t] = t;
  return seq;
}

}  // namespace mixmatch
