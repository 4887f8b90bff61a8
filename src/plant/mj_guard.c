// The error guard of millsim's direct MuJoCo bridge (src/plant/direct.rs).
//
// MuJoCo reports a fatal error (mju_error) through its log handler and assumes the handler
// never returns: the default one prints and exits the process, the Python bindings longjmp
// back into the binding that made the call. A direct call from Rust needs the same recovery,
// but a longjmp must not cross Rust frames. So the recovery point lives here, in C: each
// guarded call sets it with sigsetjmp, the MuJoCo entry point runs (C frames only), and the
// log handler installed by millsim_mj_install_guard longjmps back to it on an error raised
// while a guarded call is running on this thread. Everything else (warnings, info, errors on
// threads or calls that are not guarded, e.g. the Python bindings' own calls, which install
// their thread-local handler in front of this one anyway) goes to the handler that was
// installed before, unchanged.
//
// The shim does not link against MuJoCo: it is given the entry points Rust found with dlsym
// in the libmujoco the Python package loaded.

// sigsetjmp / siglongjmp are POSIX, not C11.
#define _POSIX_C_SOURCE 200809L

#include <setjmp.h>
#include <stddef.h>
#include <string.h>

// The leading fields of mjLogMessage (mjtype.h, MuJoCo 4.0.1; direct.rs refuses any other
// version): level (mjtLogLevel), topic, subject.
typedef struct {
  int level;
  int topic;
  char subject[1024];
} millsim_log_message;

// mjLOG_ERROR of mjtLogLevel (mjtype.h, MuJoCo 4.0.1).
#define MILLSIM_MJ_LOG_ERROR 3

typedef void (*millsim_log_handler)(const millsim_log_message*);
typedef millsim_log_handler (*millsim_set_log_handler)(millsim_log_handler);
typedef void (*millsim_mj_step)(const void* m, void* d);

// The handler installed before ours; called for everything the guard does not take.
static millsim_log_handler previous_handler = NULL;

// The recovery point of the guarded call running on this thread, and where its message goes.
static _Thread_local sigjmp_buf* armed = NULL;
static _Thread_local char* armed_message = NULL;
static _Thread_local size_t armed_capacity = 0;

static void guard_handler(const millsim_log_message* message) {
  if (message != NULL && message->level == MILLSIM_MJ_LOG_ERROR && armed != NULL) {
    sigjmp_buf* target = armed;
    armed = NULL;
    if (armed_message != NULL && armed_capacity > 0) {
      strncpy(armed_message, message->subject, armed_capacity - 1);
      armed_message[armed_capacity - 1] = '\0';
    }
    siglongjmp(*target, 1);
  }
  if (previous_handler != NULL) {
    previous_handler(message);
  }
}

// Puts the guard in front of MuJoCo's current global log handler (mju_setLogHandler). Rust
// calls it once per process.
void millsim_mj_install_guard(millsim_set_log_handler set_log_handler) {
  millsim_log_handler previous = set_log_handler(guard_handler);
  if (previous != guard_handler) {
    previous_handler = previous;
  }
}

// Calls step(m, d) `count` times. Returns 0, or 1 when MuJoCo raised an error: then the
// calls stopped there, mjData is in whatever state the error left it (only mj_resetData
// makes it usable again), and the error text is in `message` (NUL-terminated).
int millsim_mj_guarded_steps(millsim_mj_step step, const void* m, void* d, size_t count,
                             char* message, size_t capacity) {
  sigjmp_buf recovery;
  // Only the locals below are read after a longjmp, and none changes after sigsetjmp.
  sigjmp_buf* const outer = armed;
  char* const outer_message = armed_message;
  const size_t outer_capacity = armed_capacity;
  if (sigsetjmp(recovery, 0) != 0) {
    armed = outer;
    armed_message = outer_message;
    armed_capacity = outer_capacity;
    return 1;
  }
  armed = &recovery;
  armed_message = message;
  armed_capacity = capacity;
  for (size_t i = 0; i < count; ++i) {
    step(m, d);
  }
  armed = outer;
  armed_message = outer_message;
  armed_capacity = outer_capacity;
  return 0;
}

// Raises an error through MuJoCo's own mju_error inside a guarded call: the self-test of the
// guard (direct.rs runs it once before the first direct step).
typedef void (*millsim_mju_error)(const char* format, ...);

static millsim_mju_error self_test_error = NULL;

static void raise_self_test(const void* m, void* d) {
  (void)m;
  (void)d;
  self_test_error("%s", "millsim guard self-test");
}

int millsim_mj_guard_self_test(millsim_mju_error mju_error, char* message, size_t capacity) {
  self_test_error = mju_error;
  return millsim_mj_guarded_steps(raise_self_test, NULL, NULL, 1, message, capacity);
}
