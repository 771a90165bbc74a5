<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence name="Back off">
      <StopBase name="Stop"/>
      <BackAway name="Back away" distance="30 cm"/>
    </Sequence>
  </BehaviorTree>
</root>
