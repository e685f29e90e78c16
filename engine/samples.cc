#include "engine/samples.h"

#include <new>

namespace clpsweep::engine::samples_internal {
namespace {

// A point holds one such block at a time (its joint angles); the second
// kept one serves sweeps that alternate between two robots.
constexpr int kKept = 2;

// Set once the thread's Kept is destroyed (a plain bool outlives it): a
// block freed after that, by a static destroyed at exit, is freed at once.
thread_local bool kept_gone = false;

struct Kept {
  void* block[kKept] = {};
  size_t bytes[kKept] = {};

  ~Kept() {
    for (void* b : block) ::operator delete(b);
    kept_gone = true;
  }
};

thread_local Kept kept;

}  // namespace

void* TakeKept(size_t bytes) {
  if (!kept_gone) {
    for (int i = 0; i < kKept; ++i) {
      if (kept.block[i] != nullptr && kept.bytes[i] == bytes) {
        void* b = kept.block[i];
        kept.block[i] = nullptr;
        return b;
      }
    }
  }
  return ::operator new(bytes);
}

void GiveKept(void* block, size_t bytes) noexcept {
  if (block == nullptr) return;
  if (kept_gone) {
    ::operator delete(block);
    return;
  }
  // Most recent first; the oldest goes when both slots are full.
  ::operator delete(kept.block[kKept - 1]);
  for (int i = kKept - 1; i > 0; --i) {
    kept.block[i] = kept.block[i - 1];
    kept.bytes[i] = kept.bytes[i - 1];
  }
  kept.block[0] = block;
  kept.bytes[0] = bytes;
}

}  // namespace clpsweep::engine::samples_internal
