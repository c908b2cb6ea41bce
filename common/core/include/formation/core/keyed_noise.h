#pragma once
// Keyed random draws: every draw is a pure function of (seed, trial, robot,
// step, stream, index), a counter-based generator in the manner of Random123
// (Salmon et al., SC 2011): no engine state, so the same key gives the same
// number in `formation sim`, in the services and in any order of evaluation.
// A seed therefore means the same noise everywhere.

#include <boost/random/normal_distribution.hpp>
#include <cmath>
#include <cstdint>
#include <utility>

namespace formation::core {

/// What a draw is for; part of its key, so streams never share numbers.
enum class NoiseStream : std::uint32_t {
  kLeaderCamera = 1,    ///< (psi_j, xi_j) seen by the leader's camera
  kFollowerCamera = 2,  ///< eta_j seen by follower j's camera
  kLinkDelay = 3,       ///< a link's jitter draw for one sample
  kLinkDrop = 4,        ///< a link's loss draw for one sample
  kInitial = 5,         ///< initial errors
  kPlant = 6,           ///< a robot's wheel slip over one control period
  kStateNoise = 7,      ///< the paper's process noise z on one follower's state (loop::StateNoise)
};

struct NoiseKey {
  std::uint64_t seed = 1;
  std::uint32_t trial = 0;  ///< Monte Carlo trial (0 in a distributed run)
  std::uint32_t robot = 0;  ///< 0: the leader, j: follower j; for a link, the robot whose instance it is
  std::uint64_t step = 0;   ///< control step, or a link's sample number
  NoiseStream stream = NoiseStream::kLeaderCamera;
  std::uint32_t index = 0;  ///< several draws of one (robot, step, stream)
};

/// SplitMix64's finaliser (Steele et al., OOPSLA 2014): 64 bits well mixed.
inline std::uint64_t splitmix64_mix(std::uint64_t z) {
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}
inline constexpr std::uint64_t kSplitMixGolden = 0x9E3779B97F4A7C15ULL;

/// 64 well-mixed bits of the key (SplitMix64's finaliser chained over the fields).
inline std::uint64_t keyed_bits(const NoiseKey& k) {
  std::uint64_t h = splitmix64_mix(k.seed + kSplitMixGolden);
  h = splitmix64_mix(h ^ (((static_cast<std::uint64_t>(k.trial) << 32) | k.robot) + kSplitMixGolden));
  h = splitmix64_mix(h ^ (k.step + kSplitMixGolden));
  h = splitmix64_mix(h ^ (((static_cast<std::uint64_t>(k.stream) << 32) | k.index) + kSplitMixGolden));
  return h;
}

/// Uniform on (0, 1) (53 bits, never 0 or 1).
inline double keyed_uniform(const NoiseKey& k) {
  return (static_cast<double>(keyed_bits(k) >> 11) + 0.5) * 0x1.0p-53;
}

/// A uniform random bit generator bound to one key: SplitMix64 seeded with
/// the key's bits, so a draw that consumes a variable number of words (a
/// ziggurat's rare rejections) is still a pure function of the key.
class KeyedBits {
 public:
  using result_type = std::uint64_t;
  explicit KeyedBits(const NoiseKey& k) : state_(keyed_bits(k)) {}
  static constexpr result_type min() { return 0; }
  static constexpr result_type max() { return ~result_type{0}; }
  result_type operator()() { return splitmix64_mix(state_ += kSplitMixGolden); }

 private:
  std::uint64_t state_;
};

/// Two independent standard normal draws of one key (Boost's ziggurat over
/// KeyedBits: one 64-bit word per draw but for about 1 % rejections, and no
/// transcendental function on that path, which Box-Muller's log and sincos
/// cost on every pair).
inline std::pair<double, double> keyed_normal_pair(const NoiseKey& k) {
  KeyedBits bits(k);
  boost::random::normal_distribution<double> normal;
  const double a = normal(bits);
  return {a, normal(bits)};
}

/// One standard normal draw: the first of keyed_normal_pair(k).
inline double keyed_normal(const NoiseKey& k) {
  KeyedBits bits(k);
  return boost::random::normal_distribution<double>()(bits);
}

}  // namespace formation::core
