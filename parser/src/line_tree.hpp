#pragma once
// The matches of the grammar (grammar.hpp) on one line, as parse.cpp reads them: a flat tree of
// the kept rules' nodes, built while PEGTL parses, and the views parse.cpp converts into the
// syntax tree (syntax.hpp) from.

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <tao/pegtl.hpp>

#include "grammar.hpp"

namespace bondgraph {

// The syntax of one line as the grammar matched it: the nodes of the rules grammar.hpp keeps,
// in pre-order, each with the range of its text and its children's places. Built by the parse's
// control (TreeControl, below) as rules start, succeed and fail, in vectors that are reused from
// line to line: no allocation per node (a tree of nodes on the heap was about a third of the
// cost of reading a large model).
class LineTree {
 public:
  struct Record {
    const char* begin = nullptr;
    const char* end = nullptr;
    std::uint32_t line = 0, column = 0;
    std::uint32_t subtree_end = 0;                // one past the last node under this one
    std::uint32_t first_child = 0, children = 0;  // in children_
    int type = -1;                                // bg::node_type; kFolded once folded away
  };
  static constexpr int kFolded = -2;

  void clear() {
    records_.clear();
    children_.clear();
    open_.clear();
  }

  // Called by the control, in the order PEGTL calls it.
  template <typename ParseInput>
  void start(int type, const ParseInput& in) {
    open_.push_back({static_cast<std::uint32_t>(records_.size()),
                     static_cast<std::uint32_t>(children_.size())});
    const auto& at = in.iterator();
    records_.push_back({at.data, nullptr, static_cast<std::uint32_t>(at.line),
                        static_cast<std::uint32_t>(at.column), 0, 0, 0, type});
  }
  template <typename ParseInput>
  void success(bool fold, const ParseInput& in) {
    const std::uint32_t i = open_.back().record;
    open_.pop_back();
    close(i, in.current());
    // Folded away: the parent takes its only child in its place.
    if (fold && records_[i].children == 1) records_[i].type = kFolded;
  }
  void failure() {
    records_.resize(open_.back().record);
    children_.resize(open_.back().children);
    open_.pop_back();
  }

  // A root above all the nodes of a parse, made once it has succeeded: its children are the
  // nodes matched at the top.
  void begin_root(const char* at) { records_.push_back({at, nullptr, 0, 0, 0, 0, 0, -1}); }
  void end_root(const char* at) { close(0, at); }

  [[nodiscard]] const Record& operator[](std::uint32_t i) const { return records_[i]; }
  [[nodiscard]] std::uint32_t child(std::uint32_t k) const { return children_[k]; }

 private:
  void close(std::uint32_t i, const char* end) {
    Record& r = records_[i];
    r.end = end;
    r.subtree_end = static_cast<std::uint32_t>(records_.size());
    r.first_child = static_cast<std::uint32_t>(children_.size());
    for (std::uint32_t c = i + 1; c < r.subtree_end; c = records_[c].subtree_end) {
      std::uint32_t kept = c;
      while (records_[kept].type == kFolded) kept = children_[records_[kept].first_child];
      children_.push_back(kept);
    }
    r.children = static_cast<std::uint32_t>(children_.size()) - r.first_child;
  }

  struct Open {
    std::uint32_t record, children;  // the sizes when the rule started
  };
  std::vector<Record> records_;
  std::vector<std::uint32_t> children_;
  std::vector<Open> open_;
};

namespace line_tree {

// The grammar's control (error messages, the nesting bound), which also builds the LineTree.
template <typename Rule>
struct TreeControl : bg::control<Rule> {
  static constexpr int kType = bg::node_type<Rule>;

  template <typename ParseInput, typename... States>
  static void start(const ParseInput& in, States&... st) {
    bg::control<Rule>::start(in, st...);
    if constexpr (kType >= 0) bg::find_state<LineTree>(st...)->start(kType, in);
  }
  template <typename ParseInput, typename... States>
  static void success(const ParseInput& in, States&... st) {
    if constexpr (kType >= 0) bg::find_state<LineTree>(st...)->success(bg::folded<Rule>, in);
    bg::control<Rule>::success(in, st...);
  }
  template <typename ParseInput, typename... States>
  static void failure(const ParseInput& in, States&... st) {
    if constexpr (kType >= 0) bg::find_state<LineTree>(st...)->failure();
    bg::control<Rule>::failure(in, st...);
  }
};

// Parses `in` by `Rule` into `tree`: true when it matched.
template <typename Rule, typename ParseInput>
bool parse_into(ParseInput& in, LineTree& tree) {
  tree.clear();
  tree.begin_root(in.current());
  bg::nesting depth;
  if (!tao::pegtl::parse<Rule, tao::pegtl::nothing, TreeControl>(in, depth, tree)) return false;
  tree.end_root(in.current());
  return true;
}

class Children;

// One node of a LineTree.
class Node {
 public:
  Node(const LineTree& tree, std::uint32_t index) : tree_(&tree), index_(index) {}

  template <typename... Rules>
  [[nodiscard]] bool is() const {
    return ((record().type == bg::node_type<Rules>) || ...);
  }
  [[nodiscard]] std::string_view view() const {
    return {record().begin, static_cast<std::size_t>(record().end - record().begin)};
  }
  [[nodiscard]] std::string string() const { return std::string(view()); }
  [[nodiscard]] const char* begin() const { return record().begin; }
  [[nodiscard]] const char* end() const { return record().end; }
  [[nodiscard]] std::uint32_t line() const { return record().line; }
  [[nodiscard]] std::uint32_t column() const { return record().column; }
  [[nodiscard]] Children children() const;

 private:
  [[nodiscard]] const LineTree::Record& record() const { return (*tree_)[index_]; }
  const LineTree* tree_;
  std::uint32_t index_;
};

// A node's children, in order.
class Children {
 public:
  class iterator {
   public:
    iterator(const LineTree& tree, std::uint32_t k) : tree_(&tree), k_(k) {}
    Node operator*() const { return {*tree_, tree_->child(k_)}; }
    iterator& operator++() {
      ++k_;
      return *this;
    }
    bool operator!=(const iterator& other) const { return k_ != other.k_; }

   private:
    const LineTree* tree_;
    std::uint32_t k_;
  };

  Children(const LineTree& tree, std::uint32_t first, std::uint32_t size)
      : tree_(&tree), first_(first), size_(size) {}
  [[nodiscard]] std::size_t size() const { return size_; }
  [[nodiscard]] bool empty() const { return size_ == 0; }
  Node operator[](std::size_t k) const {
    return {*tree_, tree_->child(first_ + static_cast<std::uint32_t>(k))};
  }
  [[nodiscard]] Node front() const { return (*this)[0]; }
  [[nodiscard]] Node back() const { return (*this)[size_ - 1]; }
  [[nodiscard]] iterator begin() const { return {*tree_, first_}; }
  [[nodiscard]] iterator end() const { return {*tree_, first_ + size_}; }

 private:
  const LineTree* tree_;
  std::uint32_t first_, size_;
};

inline Children Node::children() const {
  return {*tree_, record().first_child, record().children};
}

template <typename... Rules>
bool is(const Node& n) {
  return n.is<Rules...>();
}

}  // namespace line_tree

}  // namespace bondgraph
