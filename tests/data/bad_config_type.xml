<?xml version="1.0" encoding="UTF-8"?>
<root BTCPP_format="4">
  <BehaviorTree ID="Retry">
    <Sequence name="Drive with retries">
      <PyRetry name="Attempts" num_failures="{@config.tree.nav_recovery_wait}">
        <StopBase name="Stop"/>
      </PyRetry>
    </Sequence>
  </BehaviorTree>
</root>
