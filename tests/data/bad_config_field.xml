<?xml version="1.0" encoding="UTF-8"?>
<root BTCPP_format="4">
  <BehaviorTree ID="Recover">
    <Sequence name="Recover">
      <Wait name="Let the cost map clear" duration="{@config.tree.nav_recovery_wai}"/>
    </Sequence>
  </BehaviorTree>
</root>
