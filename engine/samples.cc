#include "engine/samples.h"

#include <sys/mman.h>

#include <algorithm>
#include <mutex>
#include <new>
#include <thread>
#include <utility>
#include <vector>

namespace clpsweep::engine::samples_internal {
namespace {

constexpr size_t kPage = 4096;

size_t Rounded(size_t bytes) { return (bytes + kPage - 1) / kPage * kPage; }

// Mapped on its own: page-aligned, and out of glibc's heaps, whose reuse of
// a block this size depends on the thread's arena and on what was freed
// before.
void* MapBlock(size_t bytes) {
  void* block = mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (block == MAP_FAILED) throw std::bad_alloc();
  return block;
}

// The kept blocks of the process, most recently freed first. Leaked on
// purpose, so that a block freed by a static destroyed at exit still finds
// it.
struct Kept {
  std::mutex mutex;
  std::vector<std::pair<void*, size_t>> blocks;  // (block, rounded size)
};

Kept& TheKept() {
  static Kept* kept = new Kept;
  return *kept;
}

}  // namespace

size_t KeptCapacity() {
  static const size_t capacity = 4 * std::max(1u, std::thread::hardware_concurrency());
  return capacity;
}

size_t KeptCount() {
  Kept& kept = TheKept();
  std::lock_guard<std::mutex> lock(kept.mutex);
  return kept.blocks.size();
}

void* TakeKept(size_t bytes) {
  const size_t rounded = Rounded(bytes);
  Kept& kept = TheKept();
  {
    std::lock_guard<std::mutex> lock(kept.mutex);
    auto it = std::find_if(kept.blocks.begin(), kept.blocks.end(),
                           [&](const auto& b) { return b.second == rounded; });
    if (it != kept.blocks.end()) {
      void* block = it->first;
      kept.blocks.erase(it);
      return block;
    }
  }
  return MapBlock(rounded);
}

void GiveKept(void* block, size_t bytes) noexcept {
  if (block == nullptr) return;
  std::pair<void*, size_t> dropped{nullptr, 0};
  Kept& kept = TheKept();
  {
    std::lock_guard<std::mutex> lock(kept.mutex);
    kept.blocks.insert(kept.blocks.begin(), {block, Rounded(bytes)});
    if (kept.blocks.size() > KeptCapacity()) {
      dropped = kept.blocks.back();
      kept.blocks.pop_back();
    }
  }
  if (dropped.first != nullptr) munmap(dropped.first, dropped.second);
}

}  // namespace clpsweep::engine::samples_internal
