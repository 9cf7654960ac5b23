#pragma once
// The front end's long sequences (statements, declarations): a deque in blocks of 16 kB,
// whatever the size of its element. std::deque's blocks are 512 bytes, which holds a single
// elaborated statement (296 bytes) or two parameter declarations: a malloc for each, and 40 %
// of the memory wasted, at 10⁶ statements 230 MB.

#include <boost/container/deque.hpp>
#include <boost/container/options.hpp>

namespace bondgraph {

template <class T>
using ChunkedDeque = boost::container::deque<
    T, void, boost::container::deque_options_t<boost::container::block_bytes<16384>>>;

}  // namespace bondgraph
