/* handsim: the C library for controllers (clients/c/README.md). */

#ifndef HANDSIM_H
#define HANDSIM_H

/* Generated from clients/c/src/lib.rs by cbindgen (clients/c/cbindgen.toml): do not edit.
   Update it with: HANDSIM_UPDATE_HEADER=1 cargo test -p handsim-c --test header */

#include <stdarg.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

// What a call of this library returns.
typedef enum HandsimStatus {
  // Done: the output arguments are filled.
  HANDSIM_STATUS_OK = 0,
  // The plant finished the run (`handsim_last_error_message` names how: `completed`,
  // `aborted: …`, `plant error: …`). Close the handle.
  HANDSIM_STATUS_FINISHED = 1,
  // Nothing arrived within the timeout (the description at open, a state in
  // `handsim_next_state`). Not final: the call may be repeated.
  HANDSIM_STATUS_TIMEOUT = 2,
  // The plant's process left without finishing the run. Final: close the handle.
  HANDSIM_STATUS_PLANT_GONE = 3,
  // The plant rejected one of this controller's commands for a reason that ends its run
  // (`duplicate_id`: another process drives this id; `no_token`, `wrong_length`,
  // `non_finite`, `undecodable`). Final: close the handle.
  HANDSIM_STATUS_REJECTED = 4,
  // The plant does not speak this library's protocol (schema version), or a message
  // could not be encoded.
  HANDSIM_STATUS_PROTOCOL = 5,
  // A null pointer, a bad string, a non-finite torque, a command for a state not given,
  // a wrong number of torques…: nothing was done.
  HANDSIM_STATUS_INVALID_ARGUMENT = 6,
  // The bus configuration: a Zenoh config file, the endpoint, the credentials file.
  HANDSIM_STATUS_CONFIG = 7,
  // Zenoh failed (the session could not open or connect, a publication failed).
  HANDSIM_STATUS_BUS = 8,
  // A bug in this library (a panic, caught): the message says where.
  HANDSIM_STATUS_INTERNAL = 9,
} HandsimStatus;

// The space a plant lives in (the description's `space`).
typedef enum HandsimSpace {
  // Papers 000/001: the x–y plane, angles about z; states fill the planar object fields.
  HANDSIM_SPACE_PLANAR = 0,
  // Paper 002: states fill the `object_*_3d` fields.
  HANDSIM_SPACE_SPATIAL = 1,
} HandsimSpace;

// The grasped object (the description's `object`).
typedef enum HandsimObject {
  HANDSIM_OBJECT_NONE = 0,
  HANDSIM_OBJECT_DISC = 1,
  HANDSIM_OBJECT_PIVOTED = 2,
  HANDSIM_OBJECT_SLAB = 3,
  HANDSIM_OBJECT_SPHERE = 4,
} HandsimObject;

// An open controller: its Zenoh session and the protocol's state. Opaque.
typedef struct HandsimController HandsimController;

// The plant's description. The strings stay valid until `handsim_close`.
typedef struct HandsimDescription {
  uint32_t schema_version;
  // Simulation time between two states (torques are held over it).
  uint64_t control_period_ns;
  // The length of `q_rad`, `qdot_rad_per_s` and of every command's torques.
  uint32_t joint_count;
  uint32_t finger_count;
  enum HandsimSpace space;
  enum HandsimObject object;
  // States carry the object position (planar: `object_position_m`; 3-D: position and
  // velocity).
  bool object_position_sensor;
  // States carry the object angle and angular velocity (3-D: orientation and angular
  // velocity).
  bool object_angle_sensor;
  // The scenario's name.
  const char *scenario;
  // The plant's random id of this run (every state carries it).
  const char *instance;
} HandsimDescription;

// A state to answer. `q_rad` and `qdot_rad_per_s` point to `joint_count` values owned by the
// handle, valid until the next `handsim_next_state` or `handsim_close`. An optional value
// is meaningful only when its `has_…` flag is true (it is 0 otherwise).
typedef struct HandsimState {
  // Step index (0: the initial state); answer with the same `k`.
  uint64_t k;
  // Simulation time, `k·control_period_ns`.
  uint64_t time_ns;
  // This controller (re)became the active one at this state: reset the law's memory
  // (filters, previous samples, a target taken from the first posture) before answering.
  bool takeover;
  uint32_t joint_count;
  // All joint angles, finger after finger in model order.
  const double *q_rad;
  // All joint velocities.
  const double *qdot_rad_per_s;
  // Planar: object centre (disc, slab) or pivot.
  bool has_object_position;
  double object_position_m[2];
  // Planar: object angle, counter-clockwise.
  bool has_object_angle;
  double object_angle_rad;
  bool has_object_angular_velocity;
  double object_angular_velocity_rad_per_s;
  // 3-D: centre of the object in the world frame.
  bool has_object_position_3d;
  double object_position_in_world_m[3];
  bool has_object_velocity_3d;
  double object_velocity_in_world_m_per_s[3];
  // 3-D: unit quaternion `[w, x, y, z]`, object frame to world.
  bool has_object_orientation_3d;
  double object_orientation_wxyz[4];
  bool has_object_angular_velocity_3d;
  double object_angular_velocity_in_world_rad_per_s[3];
} HandsimState;

// What the controller did and ignored so far.
typedef struct HandsimSummary {
  // Commands sent.
  uint64_t answered;
  // Times this controller became the active one.
  uint64_t takeovers;
  // States addressed to another controller.
  uint64_t standby_states;
  // States of another plant instance (ignored).
  uint64_t foreign_states;
  // States already answered or older than one seen (ignored).
  uint64_t stale_states;
  uint64_t undecodable_states;
  // Rejections of its own commands that did not end the run (`wrong_step`, `not_active`).
  uint64_t rejected;
} HandsimSummary;

#ifdef __cplusplus
extern "C" {
#endif // __cplusplus

// Opens a controller: a Zenoh session to the plant (given exactly one of `endpoint` and
// `zenoh_config_file`), the plant's description (waiting up to `start_timeout_s` seconds for
// it), and this controller's liveliness token: from here the plant may make it the active
// controller. On `HANDSIM_STATUS_OK`, `*controller` is the handle (close it with
// `handsim_close`); otherwise it is set to NULL and `handsim_last_error_message` says why.
//
// - `endpoint`: the plant's loopback endpoint, e.g. `"tcp/127.0.0.1:7447"` (what `handsim
//   plant --port 7447` listens on), or NULL.
// - `zenoh_config_file`: a Zenoh JSON5 config file used verbatim (routers, TLS), or NULL.
// - `session`: the session name (`handsim plant --session`); NULL: `"default"`.
// - `controller_id`: this controller's id; NULL: `"controller"`.
// - `credentials_file`: with `endpoint`, the bus credentials file (TOML `user`, `password`,
//   mode 0600); NULL: this user's file of the endpoint's port, which the plant creates. Must
//   be NULL with `zenoh_config_file`.
// - `start_timeout_s`: how long to wait for the plant's description (e.g. 30), more than 0
//   (the wait for the credentials file and for the connection is 10 s each).
//
// # Safety
// Every string is NULL or NUL-terminated; `controller` is NULL or writable.
enum HandsimStatus handsim_open(const char *endpoint,
                                const char *zenoh_config_file,
                                const char *session,
                                const char *controller_id,
                                const char *credentials_file,
                                double start_timeout_s,
                                struct HandsimController **controller);

// Fills `*description` with the plant's description.
//
// # Safety
// `controller` is a live handle (or NULL); `description` is NULL or writable.
enum HandsimStatus handsim_describe(const struct HandsimController *controller,
                                    struct HandsimDescription *description);

// The name of finger `index` (model order), or NULL when there is no such finger or
// `controller` is NULL. Valid until `handsim_close`.
//
// # Safety
// `controller` is a live handle or NULL.
const char *handsim_finger_name(const struct HandsimController *controller, uint32_t index);

// The number of joints of finger `index`, or 0 when there is no such finger or `controller`
// is NULL.
//
// # Safety
// `controller` is a live handle or NULL.
uint32_t handsim_finger_joint_count(const struct HandsimController *controller, uint32_t index);

// The name of joint `index` (over all joints, finger after finger, proximal to distal: the
// index into `q_rad` and the torques), or NULL when there is no such joint or `controller`
// is NULL. Valid until `handsim_close`.
//
// # Safety
// `controller` is a live handle or NULL.
const char *handsim_joint_name(const struct HandsimController *controller, uint32_t index);

// Waits for the next state this controller must answer. `HANDSIM_STATUS_OK`: `*state` is
// filled; answer it with `handsim_send_command(controller, state->k, …)` (first resetting
// the law when `state->takeover`). States for other controllers (standby), of another plant
// instance, stale or repeated ones are skipped and counted (`handsim_summary`).
//
// `timeout_s` bounds the wait for each message (negative or infinite: for ever); a silence
// that long is `HANDSIM_STATUS_TIMEOUT` (the call may be repeated). The end of the run is
// `HANDSIM_STATUS_FINISHED`; the plant leaving `HANDSIM_STATUS_PLANT_GONE`; a rejection of
// this controller's own command that ends its run `HANDSIM_STATUS_REJECTED` (a
// `wrong_step` or `not_active` rejection, of a late answer, is only counted). After one of
// these three the handle gives the same status again: close it.
//
// # Safety
// `controller` is a live handle (or NULL) used by no other thread during the call; `state`
// is NULL or writable.
enum HandsimStatus handsim_next_state(struct HandsimController *controller,
                                      double timeout_s,
                                      struct HandsimState *state);

// Answers state `k` (the one `handsim_next_state` gave last) with `torque_count` torques
// (N·m, one per joint: `joint_count`, all finite) and `signal_count` optional named values
// (recorded by the plant as `controller.<name>` columns; `signal_names` and `signal_values`
// may be NULL when `signal_count` is 0). A command for another state, a second command for
// one state, a wrong number of torques, a non-finite torque or a NULL or empty name is
// `HANDSIM_STATUS_INVALID_ARGUMENT`, and nothing is sent.
//
// # Safety
// `controller` is a live handle (or NULL) used by no other thread during the call;
// `torques_nm` points to `torque_count` values, `signal_names` to `signal_count` strings and
// `signal_values` to `signal_count` values (or NULL when the count is 0).
enum HandsimStatus handsim_send_command(struct HandsimController *controller,
                                        uint64_t k,
                                        const double *torques_nm,
                                        size_t torque_count,
                                        const char *const *signal_names,
                                        const double *signal_values,
                                        size_t signal_count);

// Fills `*summary` with what the controller did and ignored so far.
//
// # Safety
// `controller` is a live handle (or NULL); `summary` is NULL or writable.
enum HandsimStatus handsim_summary(const struct HandsimController *controller,
                                   struct HandsimSummary *summary);

// Closes the controller: withdraws its liveliness token (the plant sees it leave), closes
// its Zenoh session and frees the handle (also when an error is returned). NULL is a no-op.
//
// # Safety
// `controller` is NULL or a live handle, not used again after this call.
enum HandsimStatus handsim_close(struct HandsimController *controller);

// The message of the last call on this thread that did not return `HANDSIM_STATUS_OK` (empty
// before any): it names the problem (the argument, the rejection reason, the missing file, how
// the run finished). Valid until the next such call on this thread; never NULL.
const char *handsim_last_error_message(void);

// The name of a status (`"ok"`, `"finished"`, `"timeout"`, …), a static string; `"unknown"` for
// a value that is not a status.
const char *handsim_status_name(int32_t status);

// The bus schema version this library speaks (a plant of another version is refused at open
// with `HANDSIM_STATUS_PROTOCOL`).
uint32_t handsim_schema_version(void);

#ifdef __cplusplus
}  // extern "C"
#endif  // __cplusplus

#endif  /* HANDSIM_H */
