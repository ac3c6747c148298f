/* Forwarding decisions as pure functions (port of firmware_proto/routing.py).
 * Directions are ARRAY directions (TN_PORT_N..W); USB is TN_PORT_USB. */
#ifndef TN_ROUTE_H
#define TN_ROUTE_H

#include <stdbool.h>
#include <stdint.h>

#define TN_NO_PORT 0xFFu
#define TN_DIR_BIT(d) ((uint8_t)(1u << (d)))
#define TN_USB_BIT ((uint8_t)(1u << 4))

#define TN_DROP_NONE 0u
#define TN_DROP_NO_ROUTE 1u
#define TN_DROP_HOP_LIMIT 2u
#define TN_DROP_NOT_ENUMERATED 3u
#define TN_DROP_BAD_ADDRESS 4u

/* What a tile knows when it routes (RouteContext). */
typedef struct {
    uint16_t me;
    uint8_t links_up; /* bit per array direction whose link is usable */
    bool root_known;
    uint16_t root;
    bool host_attached;
    uint8_t rows, cols;            /* 0 = unknown */
    uint8_t neighbour_known;       /* bit per direction with a LinkState heard */
    uint8_t neighbour_links[4];    /* that neighbour's up links, bit per array direction */
} tn_route_context;

typedef struct {
    bool deliver;
    uint8_t forward; /* TN_DIR_BIT per array direction, TN_USB_BIT */
    uint8_t drop;    /* TN_DROP_* */
} tn_route_decision;

bool tn_is_tile_address(uint16_t address);
uint8_t tn_opposite(uint8_t direction);
uint8_t tn_direction_of_port(uint8_t port, uint8_t yaw);
uint8_t tn_port_of_direction(uint8_t direction, uint8_t yaw);

/* route(ctx, frame, arrival): arrival is an array direction, TN_PORT_USB or TN_NO_PORT. */
tn_route_decision tn_route(const tn_route_context *ctx, uint16_t dst, uint8_t hops,
                           uint8_t hop_limit, uint8_t arrival);
/* next_hop: the direction toward target, or TN_NO_PORT. */
uint8_t tn_next_hop(const tn_route_context *ctx, uint16_t target, uint8_t arrival);

#endif /* TN_ROUTE_H */
