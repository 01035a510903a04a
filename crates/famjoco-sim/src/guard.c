/* MuJoCo engine errors that return to the caller instead of ending the process.
 *
 * MuJoCo 2.2 reports an engine error (e.g. "mj_stackAlloc: insufficient memory") by
 * calling mju_user_error, which must not return. The CLI's handler ends the process
 * (a job's state is undefined after it). Inside Python that would kill the interpreter,
 * so a guarded call (famjoco_guarded) sets a jump point first: the handler jumps back
 * to it with the message, across MuJoCo's C frames only (no Rust frame lies between
 * the setjmp and the longjmp), and the caller gets an error. The mjData is then
 * half-updated: the caller must not use it again. */
#include <setjmp.h>
#include <string.h>
#include <mujoco/mujoco.h>

static _Thread_local jmp_buf* guard_jmp = NULL;
static _Thread_local char guard_msg[1024];

/* Rust's fallback when no guarded call is running: prints and ends the process. */
extern void famjoco_error_fatal(const char* msg);

void famjoco_error_handler(const char* msg) {
  if (guard_jmp) {
    strncpy(guard_msg, msg, sizeof guard_msg - 1);
    guard_msg[sizeof guard_msg - 1] = 0;
    longjmp(*guard_jmp, 1);
  }
  famjoco_error_fatal(msg);
}

const char* famjoco_guard_message(void) { return guard_msg; }

/* mj_step (what = 0) or mj_forward (what = 1) under the guard: 0, or 1 after an
 * engine error (its message in famjoco_guard_message). */
int famjoco_guarded(const mjModel* m, mjData* d, int what) {
  jmp_buf buf;
  jmp_buf* volatile prev = guard_jmp;
  guard_jmp = &buf;
  if (setjmp(buf)) {
    guard_jmp = prev;
    return 1;
  }
  if (what == 0) {
    mj_step(m, d);
  } else {
    mj_forward(m, d);
  }
  guard_jmp = prev;
  return 0;
}
