// union_find.h: disjoint sets over 0..n-1 with path halving. The root of a
// set is always its smallest member, so results do not depend on the order
// of unions.
#ifndef BLENDSEG_COMMON_UNION_FIND_H_
#define BLENDSEG_COMMON_UNION_FIND_H_

#include <algorithm>
#include <cstdint>
#include <numeric>
#include <vector>

namespace blendseg {

class UnionFind {
 public:
  explicit UnionFind(int32_t n) : parent_(n) { std::iota(parent_.begin(), parent_.end(), 0); }

  int32_t Find(int32_t x) {
    while (parent_[x] != x) x = parent_[x] = parent_[parent_[x]];
    return x;
  }
  // Union joins the sets of a and b; returns false if they were one set.
  bool Union(int32_t a, int32_t b) {
    a = Find(a);
    b = Find(b);
    if (a == b) return false;
    parent_[std::max(a, b)] = std::min(a, b);
    return true;
  }

 private:
  std::vector<int32_t> parent_;
};

}  // namespace blendseg

#endif  // BLENDSEG_COMMON_UNION_FIND_H_
