<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence name="Drive somewhere">
      <StopBase name="Stop"/>
      <NavigateTo name="Drive" goal_key="{/task/where_to}"/>
    </Sequence>
  </BehaviorTree>
</root>
