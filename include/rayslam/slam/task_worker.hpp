#pragma once
/// \file task_worker.hpp
/// One worker thread running queued tasks in order (the System's asynchronous backend). The first exception a task
/// throws is kept and rethrown to the owner at its next rethrow() (wait_idle() also rethrows); later tasks still
/// run. The destructor lets the queue drain, then joins.
#include <condition_variable>
#include <deque>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <utility>

namespace rayslam {
namespace slam {

template <class Task>
class TaskWorker {
 public:
  explicit TaskWorker(std::function<void(const Task&)> run) : run_(std::move(run)), thread_([this] { loop(); }) {}
  TaskWorker(const TaskWorker&) = delete;
  TaskWorker& operator=(const TaskWorker&) = delete;
  ~TaskWorker() {
    {
      std::lock_guard<std::mutex> l(m_);
      stop_ = true;
    }
    work_cv_.notify_all();
    thread_.join();
  }

  void push(Task t) {
    {
      std::lock_guard<std::mutex> l(m_);
      queue_.push_back(std::move(t));
    }
    work_cv_.notify_one();
  }

  /// Blocks until every queued task has run, then rethrows a task's exception, if any.
  void wait_idle() {
    {
      std::unique_lock<std::mutex> l(m_);
      idle_cv_.wait(l, [&] { return queue_.empty() && !busy_; });
    }
    rethrow();
  }

  /// Tasks queued or running.
  int pending() const {
    std::lock_guard<std::mutex> l(m_);
    return int(queue_.size()) + (busy_ ? 1 : 0);
  }

  void rethrow() {
    std::exception_ptr e;
    {
      std::lock_guard<std::mutex> l(m_);
      std::swap(e, error_);
    }
    if (e) std::rethrow_exception(e);
  }

 private:
  void loop() {
    for (;;) {
      Task t;
      {
        std::unique_lock<std::mutex> l(m_);
        work_cv_.wait(l, [&] { return stop_ || !queue_.empty(); });
        if (queue_.empty()) return;  // stop requested and drained
        t = std::move(queue_.front());
        queue_.pop_front();
        busy_ = true;
      }
      try {
        run_(t);
      } catch (...) {
        std::lock_guard<std::mutex> l(m_);
        if (!error_) error_ = std::current_exception();
      }
      {
        std::lock_guard<std::mutex> l(m_);
        busy_ = false;
      }
      idle_cv_.notify_all();
    }
  }

  std::function<void(const Task&)> run_;
  mutable std::mutex m_;
  std::condition_variable work_cv_, idle_cv_;
  std::deque<Task> queue_;
  bool busy_ = false, stop_ = false;
  std::exception_ptr error_;
  std::thread thread_;  // last: started once everything above exists
};

}  // namespace slam
}  // namespace rayslam
