<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence name="Main">
      <Inverter name="Not both">
        <StopBase name="Stop"/>
        <AlwaysSuccess name="Done"/>
      </Inverter>
    </Sequence>
  </BehaviorTree>
</root>
