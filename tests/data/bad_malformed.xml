<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence name="Unclosed">
      <StopBase name="Stop"/>
  </BehaviorTree>
</root>
