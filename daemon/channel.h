#pragma once
// A bounded hand-over queue between two pipeline threads. With capacity 1 it is the second
// buffer of a double-buffered stage pair: the consumer works on frame k while frame k+1 waits.
//
// Thread rules: any number of producers and consumers; items are moved in and out, so each
// item has exactly one owner at a time.

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <mutex>
#include <optional>

namespace stereoisp {

enum class Overflow {
    Block,       // the producer waits for room (replay: nothing may be lost)
    DropOldest,  // the oldest waiting item is discarded (live: stay current)
};

template <typename T>
class Channel {
public:
    Channel(std::size_t capacity, Overflow overflow) : capacity_(capacity ? capacity : 1), overflow_(overflow) {}

    // Returns false when the channel is closed; the item is then discarded.
    bool push(T item) {
        std::unique_lock lock(mutex_);
        if (overflow_ == Overflow::Block)
            notFull_.wait(lock, [&] { return closed_ || items_.size() < capacity_; });
        if (closed_) return false;
        if (items_.size() >= capacity_) {
            items_.pop_front();
            ++dropped_;
        }
        items_.push_back(std::move(item));
        notEmpty_.notify_one();
        return true;
    }

    // Blocks until an item is there; nullopt once the channel is closed and empty.
    std::optional<T> pop() {
        std::unique_lock lock(mutex_);
        notEmpty_.wait(lock, [&] { return closed_ || !items_.empty(); });
        if (items_.empty()) return std::nullopt;
        T item = std::move(items_.front());
        items_.pop_front();
        notFull_.notify_one();
        return item;
    }

    // As pop(), but gives up after `timeout`; `closed` tells a closed channel from a timeout.
    template <typename Rep, typename Period>
    std::optional<T> popFor(std::chrono::duration<Rep, Period> timeout, bool& closed) {
        std::unique_lock lock(mutex_);
        notEmpty_.wait_for(lock, timeout, [&] { return closed_ || !items_.empty(); });
        closed = closed_ && items_.empty();
        if (items_.empty()) return std::nullopt;
        T item = std::move(items_.front());
        items_.pop_front();
        notFull_.notify_one();
        return item;
    }

    // No more pushes; items already inside are still delivered.
    void close() {
        std::lock_guard lock(mutex_);
        closed_ = true;
        notEmpty_.notify_all();
        notFull_.notify_all();
    }

    std::size_t dropped() const {
        std::lock_guard lock(mutex_);
        return dropped_;
    }

private:
    const std::size_t capacity_;
    const Overflow overflow_;
    mutable std::mutex mutex_;
    std::condition_variable notEmpty_, notFull_;
    std::deque<T> items_;
    bool closed_ = false;
    std::size_t dropped_ = 0;
};

}  // namespace stereoisp
