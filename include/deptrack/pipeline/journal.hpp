#pragma once
// The departure in progress, journalled so that a crash loses at most its
// last second: the writer stage appends every 2-D observation and 3-D
// state of the open departure (and the preroll it opened with) to one file,
// `<departures>/.open-departure.journal`, one JSON object a line, and
// flushes it to disk (fdatasync) at least once a second and when the
// departure starts. When the departure's folder is written the journal is
// removed. A service that starts and finds a journal (it was killed, or the
// power went, with a departure open) writes that departure from it — its
// observations and filtered states as they were journalled, marked
// DepartureEnd::kRecovered — and removes the journal.
//
// A journal cut off in the middle of a line (a power cut) is read up to its
// last whole line.

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "deptrack/pipeline/pipeline.hpp"

namespace deptrack::pipeline {

class DepartureJournal {
 public:
  // `path`: the journal file; its folder must exist.
  explicit DepartureJournal(std::string path, double sync_every_s = 1.0);
  ~DepartureJournal();
  DepartureJournal(const DepartureJournal&) = delete;
  DepartureJournal& operator=(const DepartureJournal&) = delete;

  // A departure opened: the journal starts afresh with its number, its
  // cameras (names and time base) and the observations kept from before
  // it (per camera), and is flushed. InputError when it cannot be written.
  void Start(int number, TimeNs first_state_t, const std::vector<io::Track2d>& preroll);
  void Observation(int camera, const io::Observation2d& obs);
  void State(const fusion::FusedState& state);
  // The departure was written: the journal goes.
  void Finish();
  bool open() const { return fd_ >= 0; }
  const std::string& path() const { return path_; }

  // The departure a journal holds, or nothing when there is none (or it
  // holds no departure start). `error` gets why the rest of a damaged one
  // was not read.
  static std::optional<DepartureSession> Recover(const std::string& path, std::string* error);

 private:
  void Append(const std::string& line);
  void SyncIfDue(bool force);
  std::string path_;
  double sync_every_s_;
  int fd_ = -1;
  std::string buffer_;
  std::int64_t last_sync_ns_ = 0;
};

}  // namespace deptrack::pipeline
