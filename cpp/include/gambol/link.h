/* gambol's in-process link: a C++ node loaded as a shared object into an in-process graph (`gambol launch FILE
 * --in-process`, gambol/inprocess_cpp.py), ROS 2's component idea. Every node folder builds its executable
 * (bin/gambol_NAME) and, from the same sources, bin/gambol_NAME.so, which exports the two functions below
 * (GAMBOL_NODE_MAIN in gambol/node.hpp writes them).
 *
 * Linked, the node runs its whole life (config, params, handshake, loop, shutdown) on the caller's thread, inside
 * gambol_node_run_linked; instead of its ZeroMQ sockets it calls the link: `send` for every frame pair it would
 * publish, `wait` wherever it would poll its sockets. The host (the in-process hub) answers `wait` by running
 * the other nodes until this one has mail or the timeout passed, and hands the mail over with gambol_link_push
 * before it returns. The node checks what it is given exactly as what it receives from a socket (sizes, kinds,
 * sources, sequence numbers), so a lockstep run gives the same state hash either way.
 *
 * A C ABI, so that the host needs no C++: the hub is Python (ctypes). docs/cpp.md, "Loaded in process".
 */
#ifndef GAMBOL_LINK_H
#define GAMBOL_LINK_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* The version of this interface: the host loads only a twin that answers it (gambol_link_abi), so a twin built
 * against another gambol's link.h stays a process instead of being called wrongly. Raise it on any change here. */
#define GAMBOL_LINK_ABI 1

/* What `wait` answers. */
enum { GAMBOL_LINK_GO_ON = 0, GAMBOL_LINK_STOP = 1, GAMBOL_LINK_KILLED = 2 };

typedef struct gambol_link {
  void* ctx; /* the host's, passed back in every call */
  /* Publish one message: the topic frame and the payload frame, as the XPUB would send them. */
  void (*send)(void* ctx, const char* topic, size_t topic_len, const char* payload, size_t payload_len);
  /* Wait up to timeout_s for mail (deliver != 0: hand it over with gambol_link_push(node, ...) before
   * returning; deliver == 0: only wait, as the handshake's wait for subscribers does). Returns GAMBOL_LINK_GO_ON,
   * GAMBOL_LINK_STOP (as SIGTERM: end the loop, shut down cleanly) or GAMBOL_LINK_KILLED (as SIGKILL: return at
   * once, nothing more is sent). */
  int (*wait)(void* ctx, void* node, double timeout_s, int deliver);
  /* How many subscribers the topic has (the handshake's count, as the XPUB's notices give it). */
  long long (*subscribers)(void* ctx, const char* topic, size_t topic_len);
  /* One log line (level: 10 debug, 20 info, 30 warning, 40 error), instead of the line on stderr. */
  void (*log)(void* ctx, int level, const char* who, const char* text);
} gambol_link;

/* GAMBOL_LINK_ABI, as the twin was built. */
int gambol_link_abi(void);

/* The node's whole life over `link`; argv as the executable's (`--config FILE`). Returns its exit code. */
int gambol_node_run_linked(int argc, char** argv, const gambol_link* link);

/* From the host's `wait`: one message for `node`, as received on its connection to `endpoint`: its topic frame,
 * how many frames it came in (2 unless it is malformed) and its last frame. */
void gambol_link_push(void* node, const char* endpoint, size_t endpoint_len, const char* topic, size_t topic_len,
                      int frames, const char* payload, size_t payload_len);

#ifdef __cplusplus
}
#endif

#endif /* GAMBOL_LINK_H */
