# A decorator over a node with a blackboard key (EternalGuard reads /ocular/mode), for tree render
# --collapse-decorators --blackboard: the key must be drawn on the decorator standing for the collapsed nodes.
root:
  type: Sequence
  name: Top
  params: {memory: false}
  children:
    - type: Inverter
      name: Outer
      child:
        type: EternalGuard
        name: Hidden guard
        params: {key: mode, op: "==", value: learn}
        child: {type: Success, name: Hidden leaf}
    - type: EternalGuard
      name: Shown guard
      params: {key: mode, op: "==", value: recognise}
      child: {type: Success, name: Collapsed leaf}
