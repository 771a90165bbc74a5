<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence name="Wait a bit">
      <Wait name="Pause" duration="1.0" stop_the_base="false"/>
    </Sequence>
  </BehaviorTree>
</root>
